#pragma once
// Running a partitioned `dnd map` (tools/partition_plan.h) on a Slurm cluster:
// the parts as one job array (`sbatch --array=0-(K-1)`, each task
// `dnd map --partition-plan PLAN --partition-index $SLURM_ARRAY_TASK_ID`) and the
// merge as a job that depends on it (`--dependency=afterok:<array>`, cancelled by
// Slurm when a part fails: `--kill-on-invalid-dep=yes`; it runs
// `dnd map-merge --plan PLAN`). Slurm does the scheduling, retries and accounting;
// this only writes the two batch scripts, submits them and, when asked, waits by
// polling squeue and reads the outcome from scontrol. The cluster must see the
// same paths (a shared file system) and the same dnd binary.
#include <string>
#include <vector>

#include "core/fs.h"
#include "tools/partition_plan.h"

namespace dnd {

struct SlurmOptions {
  std::string partition;       // sbatch --partition; empty = the cluster's default
  int cpus_per_task = 2;       // sbatch --cpus-per-task, and each job's --threads
  std::string memory;          // sbatch --mem (e.g. "8G"); empty = the cluster's default
  std::string time_limit;      // sbatch --time (e.g. "2:00:00"); empty = the cluster's default
  double poll_seconds = 2.0;   // squeue polling interval while waiting
  double timeout_seconds = 0;  // give up waiting (the jobs keep running); 0 = wait for ever
  std::string bin_dir;         // where sbatch, squeue, scontrol are; empty = PATH
  bool Check(std::string* why) const;
};

struct SlurmSubmission {
  std::string array_job_id;  // the parts
  std::string merge_job_id;  // the merge, after all parts succeeded
  fs::path array_script, merge_script, log_dir;
};

// Writes PLAN's parts_dir/slurm/{parts,merge}.sbatch and submits them (logs in
// parts_dir/slurm/logs/). `dnd_binary` is what the jobs run. Throws InputError
// with sbatch's message when a submission fails (no cluster, bad partition, ...).
SlurmSubmission SubmitPartitionedMap(const PartitionPlan& plan, const fs::path& dnd_binary,
                                     const SlurmOptions& options);

// Waits until both jobs have left the queue. Returns normally when the merge job
// completed; throws InputError naming the failed jobs, their states and the tail of
// their logs otherwise (or when options.timeout_seconds passed first).
void WaitForSlurmJobs(const SlurmSubmission& submission, const SlurmOptions& options);

}  // namespace dnd
