import os

os.environ.setdefault("DERSIM_WARP_VERBOSE", "0")
