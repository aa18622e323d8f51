"""Kernel P update against CasADi's straight-line one, in one process (a_: straight-line, b_: kernels).
Needs a checkout that still has the straight-line path (codegen.kernels.STRAIGHT_MAX_P, up to 7e6e219).
usage: PYTHONPATH=. python lab/tools/straight_vs_kernels.py lin k2 k3 k4 k5 pendulum lorenz 2
(the size names of kernels_ab.case)"""
import os, sys
sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import solcasadi.codegen.kernels as KK
from kernels_ab import compare


def straight_first(pre):
    KK.STRAIGHT_MAX_P = 10**6 if pre == "a" else 0


for n in sys.argv[1:]:
    compare(n, straight_first)
