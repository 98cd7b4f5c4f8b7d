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

// Inputs that still crash a reader (fuzz/known_crashes/<harness>/), all in the ITK/GDCM path:
//  - dicom_file/pixel_data_shorter_than_image.dcm: a 512 x 512 slice whose pixel data element
//    claims 22351 bytes and holds 12: GDCM's RAWCodec copies the full image out of the shorter
//    buffer (SIGSEGV in memcpy under gdcm::Bitmap::GetBuffer, from itk::GDCMImageIO::Read in
//    detail::readWithItk).
//  - dicom_file/gdcm_assert_*.dcm, dicom_folder/*.dcmset: corrupt headers that fail an assert()
//    inside gdcm::Reader::Read (Debian's GDCM keeps them: FileMetaInformation::ReadCompat
//    "is.good()", ReadExplicitDataElement, (VR16)ExplicitDataElement::ReadPreValue "Should not
//    happen"): SIGABRT, from itk::GDCMImageIO::CanReadFile in pickImageIO (one file) and from
//    SeriesScan::scan (a folder).
//  - nifti/itk_vnl_assert_finite_orientation*.nii: non-finite quatern/srow values: vnl_svd's
//    assert_finite aborts in itk::NiftiImageIO::SetImageIOOrientationFromNIfTI (from
//    ReadImageInformation, itk_reader.cpp).
//  - nifti/ubsan_vox_offset_float_to_uint64.nii: vox_offset 2.7e20 cast to uint64_t
//    (header_checks.cpp, NIfTI-1 branch): undefined behaviour, reported by UBSan (the fuzz and
//    asan builds); the release build reads on.
//  - metaimage/itk_metaio_huge_allocation.mha: MetaIO's M_ReadElements allocates 2^63 - 1 bytes
//    for compressed data: std::bad_alloc escapes readVolume (release: terminate).
//  - metaimage/timeout.mha: "NDims = 18446744073709551615": MetaIO's MET_Read loops on it (hangs).
// The readers have to check these headers before ITK and GDCM parse them (or parse where an abort
// cannot take the process down).
TEST(FuzzKnownCrashes, HeadersThatItkAndGdcmCannotTake) {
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
