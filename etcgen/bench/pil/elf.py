"""The linked PIL image read back: flash and RAM of the image and of the controller's objects,
the worst stack depth of a function over the call graph (``-fstack-usage`` frames, calls from
the disassembly), and the call sites of a function."""

from __future__ import annotations

import re
import subprocess
from pathlib import Path
from typing import Any

#: The controller's objects in the PIL image (the emitted sources).
CONTROLLER_OBJECTS = ("etc_law.o", "etc_model.o", "etc_step.o", "etc_ukf.o")
#: Stack budget of one etc_step call (bytes).
STACK_BUDGET = 2048


def _size(path: Path) -> tuple[int, int, int]:
    """(text, data, bss) of an object or ELF (arm-none-eabi-size; text holds .rodata)."""
    out = subprocess.run(["arm-none-eabi-size", str(path)], check=True, capture_output=True)
    text, data, bss = (int(v) for v in out.stdout.decode().splitlines()[1].split()[:3])
    return text, data, bss


def image_size(elf: Path) -> dict[str, Any]:
    """Flash (text + data) and RAM (data + bss, without the stack) of the linked image and
    of the controller's objects alone (as compiled, before --gc-sections)."""
    text, data, bss = _size(elf)
    per = {}
    for name in CONTROLLER_OBJECTS:
        obj = elf.parent / name
        if obj.exists():
            t, d, b = _size(obj)
            per[name] = {"flash": t + d, "ram": d + b}
    return {
        "image": {"flash": text + data, "ram": data + bss},
        "controller": {
            "flash": sum(v["flash"] for v in per.values()),
            "ram": sum(v["ram"] for v in per.values()),
            "per_object": per,
        },
    }


def _frames_su(build_dir: Path) -> dict[str, tuple[int, str]]:
    """Function -> (bytes, qualifier) of every .su file (the largest if a name repeats)."""
    out: dict[str, tuple[int, str]] = {}
    for su in sorted(build_dir.glob("*.su")):
        for line in su.read_text().splitlines():
            loc, nbytes, qual = line.split("\t")
            name = loc.rsplit(":", 1)[-1]
            if name not in out or int(nbytes) > out[name][0]:
                out[name] = (int(nbytes), qual)
    return out


def _disassembly(elf: Path) -> dict[str, list[tuple[str, str]]]:
    """Function -> its instructions (mnemonic, operands) from objdump of the linked image."""
    text = subprocess.run(
        ["arm-none-eabi-objdump", "-d", "--no-show-raw-insn", str(elf)],
        check=True,
        capture_output=True,
    ).stdout.decode()
    funcs: dict[str, list[tuple[str, str]]] = {}
    cur: list[tuple[str, str]] | None = None
    for line in text.splitlines():
        head = re.match(r"^[0-9a-f]+ <([^>]+)>:$", line)
        if head:
            cur = funcs.setdefault(head.group(1), [])
            continue
        ins = re.match(r"^\s+[0-9a-f]+:\s+(\S+)\s*(.*)$", line)
        if ins and cur is not None:
            cur.append((ins.group(1), ins.group(2)))
    return funcs


def _prologue_frame(code: list[tuple[str, str]]) -> int:
    """Stack bytes a function without a .su entry (the C library) reserves in its prologue."""
    total = 0
    for mnem, ops in code[:12]:
        regs = re.search(r"\{([^}]*)\}", ops)
        if mnem.startswith(("push", "stmdb")) and regs and "sp!" in ops + "sp!":
            total += 4 * _count_regs(regs.group(1))
        elif mnem.startswith("vpush") and regs:
            total += (8 if "d" in regs.group(1) else 4) * _count_regs(regs.group(1))
        elif mnem.startswith("sub") and ops.startswith("sp,"):
            imm = re.search(r"#(\d+)", ops)
            total += int(imm.group(1)) if imm else 0
    return total


def _count_regs(spec: str) -> int:
    n = 0
    for part in spec.split(","):
        a = re.findall(r"\d+", part)
        n += int(a[1]) - int(a[0]) + 1 if "-" in part and len(a) == 2 else 1
    return n


def _callees(code: list[tuple[str, str]], funcs: set[str]) -> tuple[set[str], bool]:
    """(functions called or tail-called, an indirect call or jump seen)."""
    out, indirect = set(), False
    for mnem, ops in code:
        target = re.search(r"<([^>+]+)>", ops)
        if mnem.startswith("bl") and not mnem.startswith("blx"):
            if target:
                out.add(target.group(1))
        elif mnem.startswith("blx") or (mnem.startswith("bx") and "lr" not in ops):
            indirect = True
        elif mnem.startswith("b") and target and target.group(1) in funcs:
            out.add(target.group(1))  # a tail call (a branch to another function's start)
    return out, indirect


def stack_depth(elf: Path, root: str = "etc_step") -> dict[str, Any]:
    """Worst stack depth of ``root`` over the call graph of the linked image: frames from
    -fstack-usage (.su next to the objects) or, for the C library, from the prologue; calls
    from the disassembly. Recursion or an indirect call makes it unbounded (``bounded``
    False, and the path found so far is reported)."""
    su = _frames_su(elf.parent)
    funcs = _disassembly(elf)
    flags: list[str] = []
    memo: dict[str, tuple[int, list[str]]] = {}

    def depth(f: str, path: tuple[str, ...]) -> tuple[int, list[str]]:
        if f in path:
            flags.append(f"recursion through {f}")
            return 0, [f]
        if f in memo:
            return memo[f]
        code = funcs.get(f, [])
        frame = su[f][0] if f in su else _prologue_frame(code)
        if f in su and su[f][1] != "static":
            flags.append(f"{f}: {su[f][1]} stack")
        calls, indirect = _callees(code, set(funcs))
        if indirect:
            flags.append(f"indirect call in {f}")
        best: tuple[int, list[str]] = (0, [])
        for c in sorted(calls - {f} if f not in calls else calls):
            best = max(best, depth(c, (*path, f)), key=lambda x: x[0])
        memo[f] = (frame + best[0], [f, *best[1]])
        return memo[f]

    if root not in funcs:
        raise ValueError(f"{root} is not in {elf}")
    nbytes, chain = depth(root, ())
    return {
        "root": root,
        "bytes": nbytes,
        "path": chain,
        "bounded": not flags,
        "flags": sorted(set(flags)),
        "budget": STACK_BUDGET,
        "fits": not flags and nbytes <= STACK_BUDGET,
    }


def call_sites(elf: Path, function: str) -> tuple[int, set[int]]:
    """(entry address, return addresses of every bl to it) in the linked image."""
    text = subprocess.run(
        ["arm-none-eabi-objdump", "-d", str(elf)], check=True, capture_output=True
    ).stdout.decode()
    lines = text.splitlines()
    entry, rets = -1, set()
    for i, line in enumerate(lines):
        head = re.match(rf"^([0-9a-f]+) <{re.escape(function)}>:$", line)
        if head:
            entry = int(head.group(1), 16)
        if re.search(rf"\sbl\s+[0-9a-f]+ <{re.escape(function)}>", line):
            nxt = re.match(r"^\s+([0-9a-f]+):", lines[i + 1])
            if nxt:
                rets.add(int(nxt.group(1), 16))
    if entry < 0 or not rets:
        raise ValueError(f"{function} is not called in {elf}")
    return entry, rets
