#pragma once
// Process-wide settings that the networks' libraries need to run at their speed on
// a small CPU; called first thing in main() of dnd and of the benches.
//
// 1. libtorch's OpenMP threads (libgomp) spin for a while after each parallel
//    region before they sleep. On a machine whose cores are busy with other work
//    the spinning threads take the cores from the one thread that has work, and
//    every small layer of a network waits for a time slice: on 2 cores shared with
//    two other jobs, one 640x480 `dnd query` took 3.0 s (completion 1.9 s,
//    segmenter 1.0 s) against 0.17 s with OMP_WAIT_POLICY=PASSIVE in the same
//    minute. libgomp reads the policy only when it loads, before main(), so the
//    process is restarted with it.
// 2. glibc returns freed blocks above its mmap threshold to the system, and a
//    thread other than main starts in an arena that trims itself: every query the
//    network's activations (up to ~20 MB) are mapped and faulted in again. A query
//    answered on a server thread took 150-165 ms against 105 ms on the main thread
//    (segmenter 43 vs 20 ms, completion 58 vs 31 ms, 640x480, idle machine); with
//    the thresholds raised every thread took 105 ms.

namespace dnd {

// When OMP_WAIT_POLICY is unset: sets it to PASSIVE and replaces the process with a
// fresh start of the same executable and arguments (execv of /proc/self/exe), so
// that libgomp reads it; a policy the user set is kept, and where re-executing is
// not possible the process goes on with the default. Then raises glibc's mmap and
// trim thresholds (32 MiB, 256 MiB).
void TuneRuntimeForInference(char** argv);

// The OMP_WAIT_POLICY the process runs with ("default" when unset), for reports.
const char* OpenMpWaitPolicy();

}  // namespace dnd
