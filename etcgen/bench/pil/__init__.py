"""Firmware-in-the-loop: the Cortex-M4F firmware under QEMU, driven over its UART.

``build`` cross-compiles the firmware, ``session`` runs it under QEMU (frames, controller
adapters, the scenarios, an exact execution trace), ``elf`` reads the linked image back (size,
stack depth, call sites) and ``worst_case`` gathers what ``etcgen pil`` writes for
``etcgen check --instructions FILE``.
"""

from etcgen.bench.pil.build import ARM_FLAGS, build_firmware, tools_available
from etcgen.bench.pil.elf import STACK_BUDGET, image_size, stack_depth
from etcgen.bench.pil.session import (
    PilOptimalController,
    PilPidController,
    PilSession,
    frame,
    run_pil,
    trace_instructions,
)
from etcgen.bench.pil.worst_case import (
    RESOLUTION,
    AdversarialSizes,
    admissible_costs,
    budget_bound,
    pil_text,
    worst_case_report,
)

__all__ = [
    "ARM_FLAGS",
    "RESOLUTION",
    "STACK_BUDGET",
    "AdversarialSizes",
    "PilOptimalController",
    "PilPidController",
    "PilSession",
    "admissible_costs",
    "budget_bound",
    "build_firmware",
    "frame",
    "image_size",
    "pil_text",
    "run_pil",
    "stack_depth",
    "tools_available",
    "trace_instructions",
    "worst_case_report",
]
