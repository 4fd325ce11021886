"""Reading and writing: run folders, what twoarm-mj may replace, the rerun recording and its
viewer, and the static figures."""
