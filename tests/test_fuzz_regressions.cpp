// Inputs the fuzzers found (docs/reliability.md, "Fuzzing"), replayed through the standalone
// harnesses of the build (fuzz/fuzz_<name>_standalone, each input once, no mutations): every file
// under fuzz/regressions/<name>/ must be answered without a crash (a volume, or InputError). The
// CTest smoke runs (label "fuzz") replay the same folders; this test names the file that fails.
// An input that still crashes a reader while its fix is open is kept under fuzz/known_crashes/<name>/
// (not replayed); once fixed it moves to fuzz/regressions/. None is open now.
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
  // At most 60 s an input: a hang is a finding too (timeout exits 124).
  const test::RunResult r = test::runProgram(exe.string(), {"--mutations", "0", input.string()}, "timeout 60");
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

// What the kept inputs under fuzz/regressions/ held before the readers checked them (each is now
// an InputError, replayed above):
//  - dicom_file/pixel_data_shorter_than_image.dcm: pixel data shorter than the image (SIGSEGV in
//    GDCM's RAWCodec memcpy); dicom_file/gdcm_assert_*.dcm, dicom_folder/*.dcmset: corrupt
//    headers failing an assert() inside gdcm::Reader (Debian's GDCM keeps them): an unknown value
//    representation, a file meta group alone, an item at the top level, a typed attribute with
//    another VR. The DICOM walk (io/header_checks.cpp) refuses each before GDCM parses the file,
//    and GDCM is never asked about a file without the DICOM preamble.
//  - nifti/itk_vnl_assert_finite_orientation*.nii: non-finite quatern/srow values (vnl_svd's
//    assert_finite aborted in ITK's NIfTI orientation code); nifti/ubsan_*: vox_offset 2.7e20
//    cast to uint64_t (undefined behaviour).
//  - metaimage/itk_metaio_huge_allocation.mha: MetaIO allocated 2^63 - 1 bytes (std::bad_alloc);
//    metaimage/timeout.mha: NDims = 18446744073709551615 made MET_Read loop.
TEST(FuzzRegressions, FormerCrashesAreOneLineErrorsOfTheRealProgram) {
  const fs::path root = test::sourceDir() / "fuzz" / "regressions";
  int checked = 0;
  for (const char* h : {"dicom_file", "nifti", "metaimage"})
    for (const auto& e : fs::directory_iterator(root / h)) {
      const test::RunResult r = test::runLhvis({"info", e.path().string()}, "timeout -s KILL 30");
      EXPECT_EQ(r.exitCode, 2) << e.path() << ": " << r.err;
      EXPECT_EQ(std::count(r.err.begin(), r.err.end(), '\n'), 1) << e.path() << ": " << r.err;
      EXPECT_NE(r.err.find(e.path().string()), std::string::npos) << r.err;
      ++checked;
    }
  EXPECT_GE(checked, 12);  // 7 DICOM files, 3 NIfTI, 2 MetaImage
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
