// Writing large outputs (issue 11): the parallel multi-block gzip is one standard gzip stream that
// ITK's NRRD reader and Python's gzip module read back; a strided source (|g| from the 16-byte
// gradient texels) writes the same file as a packed copy; the write stage's progress steps.
#include <cmath>
#include <cstdio>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <string>
#include <vector>

#include <gtest/gtest.h>
#include <itkImage.h>
#include <itkImageFileReader.h>
#include <itkNrrdImageIO.h>

#include "analysis/derivatives.hpp"
#include "core/parallel.hpp"
#include "io/writers.hpp"
#include "support.hpp"

namespace lhvis {
namespace {
namespace fs = std::filesystem;

std::string slurp(const fs::path& p) {
  std::ifstream in(p, std::ios::binary);
  return {std::istreambuf_iterator<char>(in), std::istreambuf_iterator<char>()};
}

// 256 x 256 x 48 texels: |g| is 12.6 MB of floats, four 4 MiB blocks (the parallel path), smooth
// in places and noisy in others so that deflate finds both matches and literals.
struct Texels {
  Geometry geometry;
  std::vector<GradientSample> samples;
  std::vector<float> magnitude;  // the packed copy of the fourth channel
};
Texels makeTexels() {
  Texels t;
  t.geometry.dims = {256, 256, 48};
  t.geometry.spacing = {0.5, 0.75, 2};
  const auto n = static_cast<std::size_t>(t.geometry.dims.count());
  t.samples.resize(n);
  t.magnitude.resize(n);
  uint32_t x = 99;
  for (std::size_t i = 0; i < n; ++i) {
    x = x * 1664525u + 1013904223u;
    const float m =
        (i / 8192) % 3 == 0 ? static_cast<float>(x >> 8) * 1e-4f : std::floor(std::sin(1e-4 * double(i)) * 50.0f);
    t.samples[i] = {1.0f, -2.0f, 3.0f, m};
    t.magnitude[i] = m;
  }
  return t;
}

NrrdArray stridedArray(const Texels& t) {
  NrrdArray a = nrrdArrayOf(t.geometry, VoxelType::Float32, &t.samples.data()->magnitude);
  a.stride = sizeof(GradientSample);
  return a;
}

// The payload after the NRRD header's blank line.
std::string payloadOf(const std::string& file) { return file.substr(file.find("\n\n") + 2); }

TEST(WriteOutputs, StridedChannelWritesTheSameFileAsAPackedCopyRawAndGzipForAnyThreadCount) {
  const Texels t = makeTexels();
  test::TempDir tmp;
  for (NrrdEncoding e : {NrrdEncoding::Raw, NrrdEncoding::Gzip}) {
    const std::string name(toString(e));
    writeNrrd(tmp / ("packed_" + name + ".nrrd"), nrrdArrayOf(t.geometry, VoxelType::Float32, t.magnitude.data()),
              NrrdWriteOptions{e, nullptr});
    for (int threads : {1, 2}) {
      setThreadCount(threads);
      const auto path = tmp / ("strided_" + name + std::to_string(threads) + ".nrrd");
      writeNrrd(path, stridedArray(t), NrrdWriteOptions{e, nullptr});
      EXPECT_EQ(slurp(path), slurp(tmp / ("packed_" + name + ".nrrd"))) << name << ", " << threads << " threads";
    }
    setThreadCount(0);
  }
  // Raw: the payload is the floats themselves.
  const std::string raw = payloadOf(slurp(tmp / "strided_raw1.nrrd"));
  ASSERT_EQ(raw.size(), t.magnitude.size() * sizeof(float));
  EXPECT_EQ(0, std::memcmp(raw.data(), t.magnitude.data(), raw.size()));
  EXPECT_NE(slurp(tmp / "strided_raw1.nrrd").find("encoding: raw\n"), std::string::npos);
}

// ITK's own NRRD reader (what 3D Slicer and lhvis' readers use) on the joined blocks.
TEST(WriteOutputs, MultiBlockGzipReadsBackThroughItk) {
  const Texels t = makeTexels();
  test::TempDir tmp;
  const auto path = tmp / "gm.nrrd";
  writeNrrd(path, stridedArray(t), NrrdWriteOptions{NrrdEncoding::Gzip, nullptr});
  using Image = itk::Image<float, 3>;
  auto reader = itk::ImageFileReader<Image>::New();
  reader->SetImageIO(itk::NrrdImageIO::New());
  reader->SetFileName(path.string());
  reader->Update();
  const Image* image = reader->GetOutput();
  const auto size = image->GetLargestPossibleRegion().GetSize();
  ASSERT_EQ(size[0], 256u);
  ASSERT_EQ(size[1], 256u);
  ASSERT_EQ(size[2], 48u);
  EXPECT_DOUBLE_EQ(image->GetSpacing()[1], 0.75);
  EXPECT_EQ(0, std::memcmp(image->GetBufferPointer(), t.magnitude.data(), t.magnitude.size() * sizeof(float)));
}

// Python's gzip/zlib modules: one gzip member (nothing after its end), the payload's exact bytes.
TEST(WriteOutputs, MultiBlockGzipIsOneStreamForPythonsGzipModule) {
  const fs::path python = "/usr/bin/python3";
  if (!fs::exists(python)) GTEST_SKIP() << python << " not found: skipping the check with Python's gzip module";
  const Texels t = makeTexels();
  test::TempDir tmp;
  const auto path = tmp / "gm.nrrd";
  writeNrrd(path, stridedArray(t), NrrdWriteOptions{NrrdEncoding::Gzip, nullptr});
  const auto expected = tmp / "expected.raw";
  std::ofstream(expected, std::ios::binary)
      .write(reinterpret_cast<const char*>(t.magnitude.data()), static_cast<std::streamsize>(t.magnitude.size() * 4));
  const std::string script =
      "import gzip, hashlib, sys, zlib\n"
      "data = open(sys.argv[1], 'rb').read()\n"
      "payload = data[data.index(b'\\n\\n') + 2:]\n"
      "d = zlib.decompressobj(31)\n"
      "out = d.decompress(payload)\n"
      "assert d.eof and not d.unused_data, 'not exactly one gzip member'\n"
      "assert gzip.decompress(payload) == out\n"
      "print(hashlib.sha256(out).hexdigest())\n";
  std::ofstream(tmp / "check.py") << script;
  const test::RunResult r = test::runProgram(python.string(), {(tmp / "check.py").string(), path.string()});
  ASSERT_EQ(r.exitCode, 0) << r.err;
  EXPECT_EQ(r.out, test::sha256(expected) + "\n");
}

TEST(WriteOutputs, ProgressStepsAreOnePer4MiBBlock) {
  NrrdArray a;
  a.type = VoxelType::Float32;
  NrrdAxis ax;
  ax.size = 1;
  a.axes = {ax};
  EXPECT_EQ(nrrdWriteSteps(a), 1u);
  a.axes[0].size = (int64_t{4} << 20) / 4;  // exactly one block
  EXPECT_EQ(nrrdWriteSteps(a), 1u);
  a.axes[0].size += 1;
  EXPECT_EQ(nrrdWriteSteps(a), 2u);
  a.axes[0].size = int64_t{512} * 512 * 300 * 2;  // lh.nrrd of a 512 x 512 x 300 CT: 600 MiB
  EXPECT_EQ(nrrdWriteSteps(a), 150u);
}

}  // namespace
}  // namespace lhvis
