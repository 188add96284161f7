"""A bound on how long a process may take to end once its work is saved.

The middleware's teardown (rcl_node_fini, then the DDS participant's deletion) now and then blocks for good: about
one node process in 300 under load (2 in about 630 stops measured), seen stuck in `Node.destroy_node`. It blocks
in C holding the GIL, so no Python thread or signal handler can run, and rclpy's own SIGTERM handler only shuts
down a context that is already shut down. A process that has closed its files and stopped its work would then be
killed with SIGKILL by `poulbot launch`, and reported as failed.

`arm_exit_watchdog` starts two timers that need no GIL: faulthandler's, which prints every thread's stack (so
the log says where the process was stuck), and a POSIX timer whose thread calls libc's `_exit` with the exit
code the process was going to return. Linux (glibc) only; elsewhere it does nothing but the stack dump."""
from __future__ import annotations

import ctypes
import ctypes.util
import faulthandler

_CLOCK_MONOTONIC = 1
_SIGEV_THREAD = 2


class _SigEvent(ctypes.Structure):
    # struct sigevent on 64-bit glibc: sigval (8 bytes), signo, notify, then a 48-byte union whose
    # SIGEV_THREAD member is (function, attributes).
    _fields_ = [("sigev_value", ctypes.c_void_p), ("sigev_signo", ctypes.c_int), ("sigev_notify", ctypes.c_int),
                ("sigev_notify_function", ctypes.c_void_p), ("sigev_notify_attributes", ctypes.c_void_p),
                ("_padding", ctypes.c_int * 8)]


class _TimeSpec(ctypes.Structure):
    _fields_ = [("tv_sec", ctypes.c_long), ("tv_nsec", ctypes.c_long)]


class _ITimerSpec(ctypes.Structure):
    _fields_ = [("it_interval", _TimeSpec), ("it_value", _TimeSpec)]


_armed: list = []  # keeps the timer id and the libc handle alive for the process's life


def arm_exit_watchdog(limit_s: float, exit_code: int) -> bool:
    """After `limit_s` seconds, print the stacks (at 80% of the limit) and end the process with `exit_code`,
    whatever the interpreter is doing. Only for a process's main, at its end: nothing disarms it. Returns
    whether the exit timer could be set (False: only the stack dump will happen)."""
    if limit_s <= 0:
        raise ValueError(f"the exit watchdog's limit must be positive, got {limit_s} s")
    faulthandler.dump_traceback_later(0.8 * limit_s, exit=False)
    if ctypes.sizeof(ctypes.c_void_p) != 8:
        return False
    try:
        libc = ctypes.CDLL(ctypes.util.find_library("c") or "libc.so.6", use_errno=True)
        exit_now = ctypes.cast(libc._exit, ctypes.c_void_p).value
        event = _SigEvent(sigev_value=ctypes.c_void_p(exit_code & 0xFF), sigev_signo=0,
                          sigev_notify=_SIGEV_THREAD, sigev_notify_function=exit_now)
        timer = ctypes.c_void_p()
        if libc.timer_create(_CLOCK_MONOTONIC, ctypes.byref(event), ctypes.byref(timer)) != 0:
            return False
        seconds = int(limit_s)
        spec = _ITimerSpec(it_value=_TimeSpec(seconds, int((limit_s - seconds) * 1e9)))
        if libc.timer_settime(timer, 0, ctypes.byref(spec), None) != 0:
            return False
    except (OSError, AttributeError):
        return False
    _armed.append((libc, timer))
    return True
