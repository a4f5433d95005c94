import llvmlite.binding as llvm
llvm.set_option("", "-pass-remarks-missed=loop-vectorize|slp-vectorizer")
llvm.set_option("", "-pass-remarks-analysis=loop-vectorize")
llvm.set_option("", "-pass-remarks=loop-vectorize|slp-vectorizer")
import sys; sys.path.insert(0, str(__import__("pathlib").Path(__file__).parent))
import numpy as np
from vplant import lanes_step_w
P = np.ones((120, 64)); X = np.ones((5, 64)); U = np.ones(64); code = np.zeros(8, np.int64)
print("compiling", flush=True)
lanes_step_w(P.ravel(), X.ravel(), U, 0.0, 2)
