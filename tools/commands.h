#pragma once
// The `dnd` subcommands. Each Add*Command registers one CLI11 subcommand whose
// callback parses, checks paths, calls one pipeline and throws on failure (main.cc
// maps exceptions to a one-line error and a non-zero exit). One file per command:
// tools/cmd_<name>.cc.
#include <CLI/CLI.hpp>

namespace dnd {

void AddSynthCommand(CLI::App& app);
void AddImportCommand(CLI::App& app);
void AddMapCommand(CLI::App& app);
void AddMapMergeCommand(CLI::App& app);
void AddLocalizeCommand(CLI::App& app);
void AddDepthCommand(CLI::App& app);
void AddQueryCommand(CLI::App& app);
void AddTrainCommand(CLI::App& app);
void AddTrainSegmenterCommand(CLI::App& app);
void AddEvalCommand(CLI::App& app);
void AddRobustnessCommand(CLI::App& app);
void AddServeCommand(CLI::App& app);
void AddDemoCommand(CLI::App& app);

// Thrown by a subcommand that is not built yet; main exits with code 3.
struct NotImplemented : std::runtime_error {
  using std::runtime_error::runtime_error;
};
// Registers a subcommand that says it does not exist yet and exits non-zero.
void AddNotImplementedCommand(CLI::App& app, const std::string& name, const std::string& help);

// --threads N (0 = all cores) shared by every command; applies to TBB and OpenCV.
void ApplyThreads(int threads);

}  // namespace dnd
