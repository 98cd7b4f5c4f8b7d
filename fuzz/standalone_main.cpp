// A libFuzzer-compatible driver for builds without libFuzzer (the gcc release build, CI): runs
// LLVMFuzzerTestOneInput on every file of the given corpus folders (recursively, in name order),
// then on a fixed number of deterministic mutations of them: bit flips, byte changes, inserts,
// deletes, truncations, duplicated runs, interesting values and splices of two inputs. The
// generator has a fixed seed, so every run tries the same inputs; a crash names the input (the
// seed file, or the mutation's number and its source) before the process dies, and
// --write-crash FILE writes each input there before it runs, so the last one is the culprit.
//
//   fuzz_nrrd_standalone [--mutations N] [--seed S] [--max-len BYTES] [--write-crash FILE] DIR_OR_FILE...
#include <algorithm>
#include <cstdint>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <iterator>
#include <string>
#include <vector>

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size);

namespace {
namespace fs = std::filesystem;

// splitmix64: the same sequence with every compiler and standard library.
struct Rng {
  uint64_t s;
  uint64_t next() {
    uint64_t z = (s += 0x9E3779B97F4A7C15ull);
    z = (z ^ (z >> 30)) * 0xBF58476D1CE4E5B9ull;
    z = (z ^ (z >> 27)) * 0x94D049BB133111EBull;
    return z ^ (z >> 31);
  }
  std::size_t below(std::size_t n) { return n == 0 ? 0 : static_cast<std::size_t>(next() % n); }
};

std::vector<uint8_t> readAll(const fs::path& p) {
  std::ifstream in(p, std::ios::binary);
  return {std::istreambuf_iterator<char>(in), std::istreambuf_iterator<char>()};
}

void mutate(std::vector<uint8_t>& b, const std::vector<std::vector<uint8_t>>& corpus, Rng& rng, std::size_t maxLen) {
  static const uint8_t interesting[] = {0, 1, 0x7f, 0x80, 0xff, '0', '9', '-', ' ', '\n', ':', '='};
  const int ops = 1 + static_cast<int>(rng.below(4));
  for (int k = 0; k < ops; ++k) {
    switch (rng.below(9)) {
      case 0:  // flip a bit
        if (!b.empty()) b[rng.below(b.size())] ^= static_cast<uint8_t>(1u << rng.below(8));
        break;
      case 1:  // a random byte
        if (!b.empty()) b[rng.below(b.size())] = static_cast<uint8_t>(rng.next());
        break;
      case 2:  // an interesting byte
        if (!b.empty()) b[rng.below(b.size())] = interesting[rng.below(sizeof interesting)];
        break;
      case 3: {  // insert bytes
        const std::size_t at = rng.below(b.size() + 1), n = 1 + rng.below(8);
        std::vector<uint8_t> ins(n);
        for (auto& c : ins) c = rng.below(2) ? static_cast<uint8_t>(rng.next()) : interesting[rng.below(sizeof interesting)];
        b.insert(b.begin() + static_cast<std::ptrdiff_t>(at), ins.begin(), ins.end());
        break;
      }
      case 4: {  // delete a run
        if (b.empty()) break;
        const std::size_t at = rng.below(b.size()), n = std::min(b.size() - at, 1 + rng.below(16));
        b.erase(b.begin() + static_cast<std::ptrdiff_t>(at), b.begin() + static_cast<std::ptrdiff_t>(at + n));
        break;
      }
      case 5:  // truncate
        b.resize(rng.below(b.size() + 1));
        break;
      case 6: {  // duplicate a run
        if (b.empty()) break;
        const std::size_t at = rng.below(b.size()), n = std::min(b.size() - at, 1 + rng.below(32));
        const std::vector<uint8_t> run(b.begin() + static_cast<std::ptrdiff_t>(at), b.begin() + static_cast<std::ptrdiff_t>(at + n));
        b.insert(b.begin() + static_cast<std::ptrdiff_t>(rng.below(b.size() + 1)), run.begin(), run.end());
        break;
      }
      case 7: {  // a decimal digit string in place of a digit (sizes, offsets, counts)
        if (b.empty()) break;
        const std::size_t at = rng.below(b.size());
        if (b[at] < '0' || b[at] > '9') break;
        static const char* numbers[] = {"0", "-1", "4294967296", "2147483647", "99999999999999999999", "1e308", "nan", "65536"};
        const char* s = numbers[rng.below(std::size(numbers))];
        b.erase(b.begin() + static_cast<std::ptrdiff_t>(at));
        b.insert(b.begin() + static_cast<std::ptrdiff_t>(at), s, s + std::strlen(s));
        break;
      }
      default: {  // splice: our head, another input's tail
        if (corpus.empty()) break;
        const auto& other = corpus[rng.below(corpus.size())];
        const std::size_t cut = rng.below(b.size() + 1), from = rng.below(other.size() + 1);
        b.resize(cut);
        b.insert(b.end(), other.begin() + static_cast<std::ptrdiff_t>(from), other.end());
        break;
      }
    }
  }
  if (b.size() > maxLen) b.resize(maxLen);
}

void run(const std::vector<uint8_t>& input, const std::string& crashFile) {
  if (!crashFile.empty()) {
    std::ofstream out(crashFile, std::ios::binary | std::ios::trunc);
    out.write(reinterpret_cast<const char*>(input.data()), static_cast<std::streamsize>(input.size()));
  }
  LLVMFuzzerTestOneInput(input.empty() ? nullptr : input.data(), input.size());
}

}  // namespace

int main(int argc, char** argv) {
  long mutations = 300;
  uint64_t seed = 12;
  std::size_t maxLen = 1 << 20;
  std::string crashFile;
  std::vector<fs::path> files;
  for (int i = 1; i < argc; ++i) {
    const std::string a = argv[i];
    auto value = [&]() -> std::string {
      if (i + 1 >= argc) {
        std::fprintf(stderr, "%s needs a value\n", a.c_str());
        std::exit(2);
      }
      return argv[++i];
    };
    if (a == "--mutations") mutations = std::stol(value());
    else if (a == "--seed") seed = std::stoull(value());
    else if (a == "--max-len") maxLen = std::stoull(value());
    else if (a == "--write-crash") crashFile = value();
    else if (fs::is_directory(a)) {
      for (const auto& e : fs::recursive_directory_iterator(a))
        if (e.is_regular_file()) files.push_back(e.path());
    } else if (fs::is_regular_file(a)) files.push_back(a);
    else if (!fs::exists(a)) std::fprintf(stderr, "note: %s does not exist, skipped\n", a.c_str());
  }
  std::sort(files.begin(), files.end());
  std::vector<std::vector<uint8_t>> corpus;
  for (const auto& f : files) {
    std::fprintf(stderr, "input %s\n", f.string().c_str());
    corpus.push_back(readAll(f));
    run(corpus.back(), crashFile);
  }
  if (corpus.empty()) {
    std::fprintf(stderr, "no inputs: give corpus folders or files\n");
    return 2;
  }
  Rng rng{seed};
  for (long m = 0; m < mutations; ++m) {
    const std::size_t src = rng.below(corpus.size());
    std::vector<uint8_t> b = corpus[src];
    mutate(b, corpus, rng, maxLen);
    std::fprintf(stderr, "mutation %ld of %s (%zu bytes)\n", m, files[src].string().c_str(), b.size());
    run(b, crashFile);
  }
  std::fprintf(stderr, "ran %zu inputs and %ld mutations\n", corpus.size(), mutations);
  return 0;
}
