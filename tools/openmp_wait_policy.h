#pragma once
// libtorch's OpenMP threads (libgomp) spin for a while after each parallel region
// before they sleep. On a machine whose cores are busy with other work, the
// spinning threads take the cores from the one thread that has work, and every
// small layer of a network waits for a time slice: on 2 cores shared with two
// other jobs, one 640x480 `dnd query` took 3.0 s (completion 1.9 s, segmenter
// 1.0 s) against 0.17 s with OMP_WAIT_POLICY=PASSIVE in the same minute.
// libgomp reads the policy only when it loads, before main(), so the process
// must be started with it.

namespace dnd {

// When OMP_WAIT_POLICY is unset: sets it to PASSIVE and replaces the process with a
// fresh start of the same executable and arguments (execv of /proc/self/exe), so
// that libgomp reads it. A policy the user set is kept. Returns (and the process
// goes on with the default policy) where re-executing is not possible.
void RestartWithPassiveOpenMpWait(char** argv);

}  // namespace dnd
