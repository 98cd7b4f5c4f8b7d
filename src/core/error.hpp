#pragma once
// Error types. InputError is for bad input from a user (a file, a flag, a header): programs turn it
// into one line on stderr and exit status 2. Programming mistakes are LHVIS_ASSERT.
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <stdexcept>
#include <string>

#include <fmt/format.h>

namespace lhvis {

class Error : public std::runtime_error {
 public:
  using std::runtime_error::runtime_error;
};

// Bad user input. what() is "<subject>: <problem>", where subject is usually a file path or a flag.
class InputError : public Error {
 public:
  InputError(const std::string& subject, const std::string& problem)
      : Error(subject.empty() ? problem : subject + ": " + problem), subject_(subject), problem_(problem) {}
  InputError(const char* subject, const std::string& problem) : InputError(std::string(subject), problem) {}
  InputError(const std::filesystem::path& file, const std::string& problem) : InputError(file.string(), problem) {}
  const std::string& subject() const { return subject_; }
  const std::string& problem() const { return problem_; }

 private:
  std::string subject_, problem_;
};

// A library option out of its range. subject() is the option's field as "Struct.field" (e.g.
// "MeanShiftOptions.bandwidth", "LhOptions.step"); programs map fields to their own names for the
// user (the command line to its flags), so that every value is validated once, in the library.
class OptionError : public InputError {
 public:
  OptionError(const std::string& field, const std::string& problem) : InputError(field, problem) {}
  const std::string& field() const { return subject(); }
};

// Thrown by long computations when their cancel token was set.
class CancelledError : public Error {
 public:
  CancelledError() : Error("cancelled") {}
};

[[noreturn]] inline void assertionFailed(const char* expr, const char* file, int line, const std::string& detail) {
  std::fprintf(stderr, "lhvis: assertion failed: %s (%s) at %s:%d\n", expr, detail.c_str(), file, line);
  std::abort();
}

}  // namespace lhvis

#if defined(LHVIS_ENABLE_ASSERTS) || !defined(NDEBUG)
// LHVIS_ASSERT(cond, "fmt", args...): on failure prints the condition and the formatted values.
#define LHVIS_ASSERT(cond, ...)                                                              \
  do {                                                                                       \
    if (!(cond)) ::lhvis::assertionFailed(#cond, __FILE__, __LINE__, fmt::format(__VA_ARGS__)); \
  } while (0)
#else
#define LHVIS_ASSERT(cond, ...) \
  do {                          \
  } while (0)
#endif
