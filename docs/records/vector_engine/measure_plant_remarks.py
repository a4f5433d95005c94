import llvmlite.binding as llvm
llvm.set_option("", "-runtime-memory-check-threshold=200")
llvm.set_option("", "-memory-check-merge-threshold=200")
import sys
if len(sys.argv) > 1:
    llvm.set_option("", "-pass-remarks-missed=loop-vectorize")
    llvm.set_option("", "-pass-remarks-analysis=loop-vectorize")
exec(open(__import__("pathlib").Path(__file__).with_name("measure_plant.py")).read())
