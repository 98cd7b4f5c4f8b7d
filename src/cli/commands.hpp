#pragma once
// Each subcommand of `lhvis` registers itself on the app; its callback runs when it is chosen.
#include <CLI/CLI.hpp>

namespace lhvis::cli {
void addInfoCommand(CLI::App& app);
void addPhantomCommand(CLI::App& app);
void addAnalyzeCommand(CLI::App& app);
void addTraceCommand(CLI::App& app);
void addClusterCommand(CLI::App& app);
void addSweepCommand(CLI::App& app);
void addRenderCommand(CLI::App& app);
// The viewer returns its own exit status (a failed script: 2) through exitStatus.
void addViewCommand(CLI::App& app, int& exitStatus);
}  // namespace lhvis::cli
