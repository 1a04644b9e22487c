"""The verification kit shipped with an emitted controller: back-to-back vectors and
a pure-C runner (host and QEMU), structural coverage, fuzzing, the coding-standard report."""
