"""The verification kit shipped with an emitted controller (issue 8): back-to-back vectors and
a pure-C runner (host and QEMU), structural coverage, fuzzing, the coding-standard report."""
