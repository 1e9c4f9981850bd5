#pragma once
// The --help layout of every dnd command: CLI11's, except that a negatable flag
// ("--rival,!--no-rival") is listed as "--rival,--no-rival" without CLI11's
// "{false}", which reads as if the flag were off by default (its help line says
// what the default is).
#include <memory>
#include <string>

#include <CLI/CLI.hpp>

namespace dnd {

class HelpFormatter : public CLI::Formatter {
 public:
  std::string make_option_name(const CLI::Option* option, bool is_positional) const override;
};

// Sets HelpFormatter on `app`; call before adding subcommands, which take their
// parent's formatter when created.
void UseDndHelpFormatter(CLI::App* app);

}  // namespace dnd
