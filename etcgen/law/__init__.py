"""The control law as a data structure: the fixed-point row format and status codes, the search
index, the tables, the bit-exact Python model of the C search and its cost model. The C code
generator (:mod:`etcgen.codegen`) and the Python step (:mod:`etcgen.control`) both use it."""
