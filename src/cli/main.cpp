// The `lhvis` command line: a thin shell around the core library. Bad input ends with one line on
// stderr and exit status 2.
#include <csignal>
#include <cstdio>
#include <cstring>
#include <exception>
#include <filesystem>
#include <new>
#include <string>

#include <CLI/CLI.hpp>

#include "cli/commands.hpp"
#include "core/error.hpp"
#include "core/interrupt.hpp"

namespace {
// The contract is one line on stderr; a message from a library may still carry line breaks.
std::string oneLine(std::string s) {
  for (char& c : s)
    if (c == '\n' || c == '\r') c = ' ';
  while (!s.empty() && s.back() == ' ') s.pop_back();
  return s;
}

// "PATH: PROBLEM" (or "PATH -> PATH2: PROBLEM") for a filesystem_error.
std::string filesystemProblem(const std::filesystem::filesystem_error& e) {
  std::string subject = e.path1().string();
  if (!e.path2().empty()) subject += " -> " + e.path2().string();
  const std::string problem = e.code() ? e.code().message() : std::string(e.what());
  return subject.empty() ? problem : subject + ": " + problem;
}

// What a flag takes, from CLI11's type name of the option (FLOAT, INT, UINT, ...).
std::string expectedKind(const CLI::App& app, const std::string& name) {
  for (const CLI::App* sub : app.get_subcommands()) {
    for (const CLI::Option* opt : sub->get_options()) {
      if (!opt->check_name(name)) continue;
      const std::string t = opt->get_type_name();
      if (t.rfind("FLOAT", 0) == 0) return "a number";
      if (t.rfind("UINT", 0) == 0) return "a whole number >= 0";
      if (t.rfind("INT", 0) == 0) return "a whole number";
    }
  }
  return "a valid value";
}

std::string conversionProblem(const CLI::App& app, const std::string& what) {
  const std::string prefix = "Could not convert: ";
  const auto eq = what.find(" = ");
  if (what.rfind(prefix, 0) != 0 || eq == std::string::npos) return what;
  const std::string name = what.substr(prefix.size(), eq - prefix.size());
  const std::string value = what.substr(eq + 3);
  return name + ": " + value + " is not " + expectedKind(app, name);
}
}  // namespace

int main(int argc, char** argv) {
  // Ctrl-C and SIGTERM cancel the running job through the process' cancel token: it unwinds as a
  // CancelledError (temporaries removed) and ends with exit status 130. The viewer keeps the
  // default handling (its own loop and jobs would not end on the token).
  if (!(argc > 1 && std::strcmp(argv[1], "view") == 0)) lhvis::installInterruptHandlers();
  // A file-size limit (ulimit -f) makes a write fail with EFBIG, reported like a full disk, rather
  // than killing the process with SIGXFSZ half-way through a file.
  std::signal(SIGXFSZ, SIG_IGN);
  CLI::App app{"lhvis: classify and render CT/MRI volumes with LH histograms and mean shift clustering"};
  app.require_subcommand(1);
  app.set_version_flag("--version", "lhvis 0.1.0");
  lhvis::cli::addInfoCommand(app);
  lhvis::cli::addPhantomCommand(app);
  lhvis::cli::addAnalyzeCommand(app);
  lhvis::cli::addTraceCommand(app);
  lhvis::cli::addClusterCommand(app);
  lhvis::cli::addSweepCommand(app);
  lhvis::cli::addRenderCommand(app);
  int viewStatus = 0;
  lhvis::cli::addViewCommand(app, viewStatus);
  try {
    app.parse(argc, argv);
    if (viewStatus != 0) return viewStatus;
  } catch (const CLI::CallForHelp& e) {
    return app.exit(e);
  } catch (const CLI::CallForAllHelp& e) {
    return app.exit(e);
  } catch (const CLI::CallForVersion& e) {
    return app.exit(e);
  } catch (const CLI::ConversionError& e) {
    // "Could not convert: --sigma = abc" -> "--sigma: abc is not a number": the flag first, the
    // value as typed, and what the flag takes.
    std::fprintf(stderr, "lhvis: %s (see lhvis --help)\n", oneLine(conversionProblem(app, e.what())).c_str());
    return 2;
  } catch (const CLI::ParseError& e) {
    std::fprintf(stderr, "lhvis: %s (see lhvis --help)\n", oneLine(e.what()).c_str());
    return 2;
  } catch (const lhvis::InputError& e) {
    std::fprintf(stderr, "lhvis: %s\n", oneLine(e.what()).c_str());
    return 2;
  } catch (const lhvis::CancelledError&) {
    const int sig = lhvis::interruptSignal();
    if (sig != 0) std::fprintf(stderr, "lhvis: interrupted by %s; nothing half-written was left\n", sig == SIGTERM ? "SIGTERM" : "SIGINT");
    else std::fprintf(stderr, "lhvis: cancelled\n");
    return 130;
  } catch (const std::filesystem::filesystem_error& e) {
    // The last resort for a file system call that a reader or writer did not guard: a path the
    // user gave (too long, a symlink loop, no permission, a file where a folder should be) is the
    // user's error, not a bug. The message names the path from the exception.
    std::fprintf(stderr, "lhvis: %s\n", oneLine(filesystemProblem(e)).c_str());
    return 2;
  } catch (const std::bad_alloc&) {
    std::fprintf(stderr, "lhvis: out of memory\n");
    return 1;
  } catch (const std::exception& e) {
    std::fprintf(stderr, "lhvis: internal error: %s\n", oneLine(e.what()).c_str());
    return 1;
  }
  return 0;
}
