// dnd: map-aided metric dense depth for crowded indoor venues. One binary, a table
// of subcommands (tools/commands.h); errors become one line on stderr and a
// non-zero exit.
#include <cstdio>
#include <iostream>

#include "core/error.h"
#include "tools/commands.h"
#include "tools/help_formatter.h"
#include "core/runtime_tuning.h"

int main(int argc, char** argv) {
  dnd::TuneRuntimeForInference(argv);
  CLI::App app{
      "dnd: metric 6-DoF pose and dense depth for cameras in a mapped indoor venue.\n"
      "Typical flow: synth|import -> map -> localize -> depth (or query) -> eval.\n"
      "Run 'dnd <command> --help' for each command's options."};
  dnd::UseDndHelpFormatter(&app);
  app.require_subcommand(1);
  app.set_version_flag("--version", "dnd 0.1.0");
  dnd::AddSynthCommand(app);
  dnd::AddImportCommand(app);
  dnd::AddMapCommand(app);
  dnd::AddMapMergeCommand(app);
  dnd::AddLocalizeCommand(app);
  dnd::AddDepthCommand(app);
  dnd::AddQueryCommand(app);
  dnd::AddTrainCommand(app);
  dnd::AddTrainSegmenterCommand(app);
  dnd::AddEvalCommand(app);
  dnd::AddRobustnessCommand(app);
  dnd::AddServeCommand(app);
  dnd::AddDemoCommand(app);

  std::string command = "dnd";
  try {
    app.parse(argc, argv);
    return 0;
  } catch (const CLI::ParseError& e) {
    // --help / --version exit 0; a bad flag prints CLI11's one-line reason and exits 2
    // like any other bad input.
    return app.exit(e) == 0 ? 0 : 2;
  } catch (const dnd::NotImplemented& e) {
    std::cerr << "dnd: " << e.what() << "\n";
    return 3;
  } catch (const dnd::InputError& e) {
    std::cerr << "dnd: error: " << e.what() << "\n";
    return 2;
  } catch (const std::exception& e) {
    std::cerr << "dnd: error: " << e.what() << "\n";
    return 1;
  }
}
