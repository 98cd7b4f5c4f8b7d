#pragma once
// Each subcommand of `lhvis` registers itself on the app; its callback runs when it is chosen.
#include <CLI/CLI.hpp>

namespace lhvis::cli {
void addInfoCommand(CLI::App& app);
void addPhantomCommand(CLI::App& app);
}  // namespace lhvis::cli
