#include "tools/slurm_scheduler.h"

#include <sys/wait.h>

#include <array>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <fstream>
#include <regex>
#include <sstream>
#include <thread>

#include <fmt/format.h>

#include "core/error.h"

namespace dnd {
namespace {

// One argument for /bin/sh, single-quoted.
std::string Quote(const std::string& arg) {
  std::string out = "'";
  for (char c : arg) out += c == '\'' ? std::string("'\\''") : std::string(1, c);
  return out + "'";
}

std::string Tool(const SlurmOptions& options, const std::string& name) {
  return Quote(options.bin_dir.empty() ? name : (fs::path(options.bin_dir) / name).string());
}

// Runs a shell command; its stdout+stderr and exit status.
int Capture(const std::string& command, std::string* output) {
  output->clear();
  FILE* pipe = ::popen((command + " 2>&1").c_str(), "r");
  if (!pipe) throw InputError("cannot run: " + command);
  std::array<char, 4096> buffer;
  size_t n = 0;
  while ((n = std::fread(buffer.data(), 1, buffer.size(), pipe)) > 0) output->append(buffer.data(), n);
  const int status = ::pclose(pipe);
  return WIFEXITED(status) ? WEXITSTATUS(status) : 128;
}

std::string Trim(std::string s) {
  while (!s.empty() && std::isspace(static_cast<unsigned char>(s.back()))) s.pop_back();
  size_t i = 0;
  while (i < s.size() && std::isspace(static_cast<unsigned char>(s[i]))) ++i;
  return s.substr(i);
}

// sbatch reads #SBATCH lines only up to the first command: `extra` directives go here too.
std::string Header(const std::string& name, const SlurmOptions& options, const fs::path& log,
                   const std::string& extra = "") {
  std::string h = "#!/bin/bash\n" + extra;
  h += fmt::format("#SBATCH --job-name={}\n", name);
  h += fmt::format("#SBATCH --cpus-per-task={}\n", options.cpus_per_task);
  h += fmt::format("#SBATCH --output={}\n", log.string());
  if (!options.partition.empty()) h += fmt::format("#SBATCH --partition={}\n", options.partition);
  if (!options.memory.empty()) h += fmt::format("#SBATCH --mem={}\n", options.memory);
  if (!options.time_limit.empty()) h += fmt::format("#SBATCH --time={}\n", options.time_limit);
  return h + "set -euo pipefail\n";
}

std::string Submit(const SlurmOptions& options, const std::string& args, const fs::path& script) {
  std::string out;
  const std::string command = Tool(options, "sbatch") + " --parsable " + args + " " + Quote(script.string());
  const int rc = Capture(command, &out);
  // --parsable prints "<id>" or "<id>;<cluster>".
  const std::string id = Trim(out).substr(0, Trim(out).find(';'));
  if (rc != 0 || id.empty() || !std::regex_match(id, std::regex("[0-9]+")))
    throw InputError(fmt::format("sbatch failed (exit {}) for {}: {}", rc, script.string(), Trim(out)));
  return id;
}

// JobState of each job (array tasks: one line each) that scontrol still knows.
std::vector<std::pair<std::string, std::string>> JobStates(const SlurmOptions& options, const std::string& id) {
  std::string out;
  std::vector<std::pair<std::string, std::string>> states;
  if (Capture(Tool(options, "scontrol") + " -o show job " + Quote(id), &out) != 0) return states;
  const std::regex job("JobId=([0-9_\\[\\]-]+)"), array_task("ArrayJobId=([0-9]+) ArrayTaskId=([0-9]+)"),
      state("JobState=([A-Z_]+)");
  std::istringstream lines(out);
  std::string line;
  while (std::getline(lines, line)) {
    std::smatch m, t, s;
    if (!std::regex_search(line, s, state)) continue;
    std::string name = std::regex_search(line, t, array_task) ? t[1].str() + "_" + t[2].str()
                       : std::regex_search(line, m, job)      ? m[1].str()
                                                              : id;
    states.push_back({name, s[1].str()});
  }
  return states;
}

std::string LogTail(const fs::path& file, size_t max_chars = 1500) {
  std::ifstream in(file);
  if (!in) return "(no log " + file.string() + ")";
  std::stringstream ss;
  ss << in.rdbuf();
  const std::string text = ss.str();
  return text.size() > max_chars ? "..." + text.substr(text.size() - max_chars) : text;
}

}  // namespace

bool SlurmOptions::Check(std::string* why) const {
  auto fail = [&](const std::string& m) {
    if (why) *why = m;
    return false;
  };
  if (cpus_per_task < 1) return fail(fmt::format("--slurm-cpus must be >= 1 (got {})", cpus_per_task));
  if (!(poll_seconds > 0) || !std::isfinite(poll_seconds)) return fail("the squeue polling interval must be > 0 s");
  if (!(timeout_seconds >= 0) || !std::isfinite(timeout_seconds)) return fail("the Slurm wait timeout must be >= 0 s");
  // Values go into #SBATCH lines: one line each.
  for (const std::string* v : {&partition, &memory, &time_limit})
    if (v->find_first_of("\n\r") != std::string::npos) return fail("Slurm options must be single-line values");
  return true;
}

SlurmSubmission SubmitPartitionedMap(const PartitionPlan& plan, const fs::path& dnd_binary,
                                     const SlurmOptions& options) {
  std::string why;
  if (!options.Check(&why)) throw InputError("dnd map --scheduler slurm: " + why);
  SlurmSubmission sub;
  const fs::path dir = plan.parts_dir / "slurm";
  sub.log_dir = dir / "logs";
  fs::remove_all(sub.log_dir);  // an earlier submission's logs would be mistaken for these
  fs::create_directories(sub.log_dir);
  sub.array_script = dir / "parts.sbatch";
  sub.merge_script = dir / "merge.sbatch";
  const std::string dnd = Quote(fs::absolute(dnd_binary).string());
  const std::string threads = std::to_string(options.cpus_per_task);
  WriteTextFile(
      sub.array_script,
      Header("dnd-map-parts", options, sub.log_dir / "part_%a.log",
             fmt::format("#SBATCH --array=0-{}\n", plan.parts.size() - 1)) +
          fmt::format("exec {} map --partition-plan {} --partition-index \"$SLURM_ARRAY_TASK_ID\" --threads {}\n", dnd,
                      Quote(plan.File().string()), threads));
  WriteTextFile(sub.merge_script, Header("dnd-map-merge", options, sub.log_dir / "merge.log") +
                                      fmt::format("exec {} map-merge --plan {} --threads {}\n", dnd,
                                                  Quote(plan.File().string()), threads));
  sub.array_job_id = Submit(options, "", sub.array_script);
  sub.merge_job_id =
      Submit(options, "--kill-on-invalid-dep=yes --dependency=afterok:" + sub.array_job_id, sub.merge_script);
  return sub;
}

void WaitForSlurmJobs(const SlurmSubmission& sub, const SlurmOptions& options) {
  const auto start = std::chrono::steady_clock::now();
  const std::string ids = sub.array_job_id + "," + sub.merge_job_id;
  for (;;) {
    std::string out;
    const int rc = Capture(Tool(options, "squeue") + " -h -o %i -j " + Quote(ids), &out);
    // squeue exits non-zero for ids it no longer knows (all finished and purged).
    if (rc != 0 || Trim(out).empty()) break;
    const double waited = std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
    if (options.timeout_seconds > 0 && waited > options.timeout_seconds)
      throw InputError(
          fmt::format("Slurm jobs {} still queued or running after {:.0f} s (left running; scancel {} to stop them)",
                      ids, waited, ids));
    std::this_thread::sleep_for(std::chrono::duration<double>(options.poll_seconds));
  }
  const auto merge = JobStates(options, sub.merge_job_id);
  if (!merge.empty() && merge[0].second == "COMPLETED") return;
  std::string report;
  for (const auto& [job, state] : JobStates(options, sub.array_job_id)) {
    report += fmt::format("\n  part job {}: {}", job, state);
    if (state != "COMPLETED") {
      const std::string task = job.substr(job.find('_') + 1);
      report += "\n" + LogTail(sub.log_dir / ("part_" + task + ".log"));
    }
  }
  report +=
      fmt::format("\n  merge job {}: {}", sub.merge_job_id, merge.empty() ? "unknown to scontrol" : merge[0].second);
  if (!merge.empty() && merge[0].second != "CANCELLED") report += "\n" + LogTail(sub.log_dir / "merge.log");
  throw InputError("the partitioned map's Slurm jobs did not complete:" + report);
}

}  // namespace dnd
