// Inputs the fuzzers found (docs/reliability.md, "Fuzzing"), replayed through the standalone
// harnesses of the build (fuzz/fuzz_<name>_standalone, each input once, no mutations): every file
// under fuzz/regressions/<name>/ must be answered without a crash (a volume, or InputError). The
// CTest smoke runs (label "fuzz") replay the same folders; this test names the file that fails.
// Inputs under fuzz/known_crashes/<name>/ still crash a reader: their test is skipped until the
// reader work fixes them, when the files move to fuzz/regressions/ and the skip goes.
#include <algorithm>
#include <filesystem>
#include <string>
#include <vector>

#include <gtest/gtest.h>

#include "core/error.hpp"
#include "support.hpp"
#include "tf/tf_json.hpp"

namespace lhvis {
namespace {
namespace fs = std::filesystem;

fs::path harness(const std::string& name) { return fs::path(LHVIS_BINARY_DIR) / "fuzz" / ("fuzz_" + name + "_standalone"); }

// Replays one kept input; the harness' exit status is 0 unless a reader crashed or threw
// something other than InputError.
void expectNoCrash(const std::string& name, const fs::path& input) {
  const fs::path exe = harness(name);
  if (!fs::exists(exe)) GTEST_SKIP() << exe << " is not built (LHVIS_BUILD_FUZZ=OFF)";
  const test::RunResult r = test::runProgram(exe.string(), {"--mutations", "0", input.string()});
  EXPECT_EQ(r.exitCode, 0) << input << " crashed " << exe.filename() << ":\n"
                           << r.err.substr(r.err.size() > 4000 ? r.err.size() - 4000 : 0);
}

TEST(FuzzRegressions, EveryKeptInputIsAnsweredWithoutACrash) {
  const fs::path root = test::sourceDir() / "fuzz" / "regressions";
  int replayed = 0;
  if (fs::is_directory(root)) {
    std::vector<fs::path> files;
    for (const auto& e : fs::recursive_directory_iterator(root))
      if (e.is_regular_file() && e.path().filename() != "README.md") files.push_back(e.path());
    std::sort(files.begin(), files.end());
    for (const auto& f : files) {
      // fuzz/regressions/<harness>/<file>
      const std::string name = fs::relative(f, root).begin()->string();
      expectNoCrash(name, f);
      ++replayed;
    }
  }
  if (replayed == 0) GTEST_SKIP() << "no kept inputs under " << root;
}

// Inputs that still crash: DICOM files that GDCM (Debian's build keeps its assert()s) cannot take.
//  - known_crashes/dicom_file/pixel_data_shorter_than_image.dcm: a 512 x 512 slice whose pixel data
//    element claims 22351 bytes and holds 12: GDCM's RAWCodec copies the full image out of the
//    shorter buffer (SIGSEGV in memcpy under gdcm::Bitmap::GetBuffer, from itk::GDCMImageIO::Read
//    in detail::readWithItk).
//  - known_crashes/dicom_file/gdcm_assert_*.dcm, known_crashes/dicom_folder/*.dcmset: corrupt
//    headers that fail an assert() inside gdcm::Reader::Read (FileMetaInformation::ReadCompat
//    "is.good()", ReadExplicitDataElement, (VR16)ExplicitDataElement::ReadPreValue "Should not
//    happen"): SIGABRT, from itk::GDCMImageIO::CanReadFile in pickImageIO (one file) and from
//    SeriesScan::scan (a folder).
// The reader has to check a DICOM file's structure before GDCM parses it (or parse it where an
// abort cannot take the process down).
TEST(FuzzKnownCrashes, DicomFilesThatGdcmCannotTake) {
  GTEST_SKIP() << "known crash, fixed by the reader work";
  const fs::path root = test::sourceDir() / "fuzz" / "known_crashes";
  for (const auto& e : fs::recursive_directory_iterator(root))
    if (e.is_regular_file()) expectNoCrash(fs::relative(e.path(), root).begin()->string(), e.path());
}

// The fix the fuzzers led to in the JSON readers: a number beyond double's range is bad input.
TEST(FuzzRegressions, JsonNumberOverflowIsAnInputError) {
  try {
    (void)transferFunctionFromString(R"({"format": "lhvis-tf", "version": 1, "kind": "1d", "points": [{"value": 1e999,
        "color": [0, 0, 0], "opacity": 0}]})", "tf.json");
    FAIL() << "no error";
  } catch (const InputError& e) {
    EXPECT_NE(std::string(e.what()).find("tf.json: not valid JSON: number overflow"), std::string::npos) << e.what();
  }
}

}  // namespace
}  // namespace lhvis
