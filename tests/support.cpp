#include <cstring>
#include "support.hpp"

#include <atomic>
#include <cstdio>
#include <cstdlib>
#include <fstream>
#include <sstream>
#include <vector>

#include <fmt/format.h>
#include <zlib.h>

#include "core/error.hpp"
#include "io/writers.hpp"

#include <sys/wait.h>
#include <unistd.h>

namespace lhvis::test {

void expectOptionError(const std::function<void()>& f, const std::string& field, const std::string& part) {
  try {
    f();
    ADD_FAILURE() << "no OptionError";
  } catch (const OptionError& e) {
    EXPECT_EQ(e.field(), field);
    EXPECT_NE(std::string(e.what()).find(part), std::string::npos) << e.what();
  }
}

PhantomOptions writePhantomFile(const std::filesystem::path& file, PhantomKind kind, int64_t side) {
  PhantomOptions po;
  po.kind = kind;
  po.dims = {side, side, side};
  writeVolume(file, makePhantom(po));
  return po;
}

Volume floatField(Dims d, Vec3d spacing, const std::function<double(double, double, double)>& f) {
  Geometry g;
  g.dims = d;
  g.spacing = spacing;
  Volume v(g, VoxelType::Float32);
  float* p = v.data<float>();
  for (int64_t k = 0; k < d.z; ++k)
    for (int64_t j = 0; j < d.y; ++j)
      for (int64_t i = 0; i < d.x; ++i) p[d.index(i, j, k)] = static_cast<float>(f(double(i), double(j), double(k)));
  return v;
}
namespace fs = std::filesystem;

fs::path sharedDataDir() {
  if (const char* env = std::getenv("LHVIS_DATA_DIR")) {
    fs::path p(env);
    return fs::is_directory(p) ? p : fs::path();
  }
  const fs::path p = fs::path(LHVIS_SOURCE_DIR) / ".." / "shared" / "data";
  return fs::is_directory(p) ? fs::canonical(p) : fs::path();
}

fs::path dataPath(const std::string& relative) { return sharedDataDir() / relative; }

fs::path sourceDir() { return fs::path(LHVIS_SOURCE_DIR); }

TempDir::TempDir() {
  static std::atomic<int> counter{0};
  const auto* info = ::testing::UnitTest::GetInstance()->current_test_info();
  std::string name = info ? std::string(info->test_suite_name()) + "." + info->name() : "test";
  for (char& c : name)
    if (c == '/') c = '_';
  path_ = fs::path(LHVIS_BINARY_DIR) / "test-tmp" / (name + "-" + std::to_string(::getpid()) + "-" + std::to_string(counter++));
  fs::remove_all(path_);
  fs::create_directories(path_);
}

TempDir::~TempDir() {
  if (!std::getenv("LHVIS_KEEP_TEMP")) {
    std::error_code ec;
    fs::remove_all(path_, ec);
  }
}

namespace {
std::string quote(const std::string& s) {
  std::string q = "'";
  for (char c : s) q += c == '\'' ? std::string("'\\''") : std::string(1, c);
  return q + "'";
}
std::string slurp(const fs::path& p) {
  std::ifstream in(p, std::ios::binary);
  std::stringstream ss;
  ss << in.rdbuf();
  return ss.str();
}
}  // namespace

RunResult runLhvis(const std::vector<std::string>& args, const std::string& extraEnv) {
  return runProgram(LHVIS_EXE, args, extraEnv);
}

std::string tinyNifti(float slope, float intercept) {
  std::string h(352, '\0');
  auto put = [&](std::size_t at, auto v) { std::memcpy(h.data() + at, &v, sizeof(v)); };  // little-endian host
  put(0, int32_t{348});
  const int16_t dim[8] = {3, 4, 3, 2, 1, 1, 1, 1};
  for (int i = 0; i < 8; ++i) put(40 + 2 * static_cast<std::size_t>(i), dim[i]);
  put(70, int16_t{2});  // DT_UINT8
  put(72, int16_t{8});  // bits per voxel
  for (int i = 0; i < 4; ++i) put(76 + 4 * static_cast<std::size_t>(i), 1.0f);  // pixdim
  put(108, 352.0f);                                                               // vox_offset
  put(112, slope);                                                                // scl_slope
  put(116, intercept);                                                            // scl_inter
  h.replace(344, 4, std::string("n+1\0", 4));
  for (int i = 0; i < 24; ++i) h += static_cast<char>(i);
  return h;
}

RunResult runUnderXvfb(const std::vector<std::string>& args) {
  RunResult r = runProgram("xvfb-run", args);
  for (int again = 0; again < 3 && r.exitCode == 5 && r.err.find("cleaning up temporary directory") != std::string::npos; ++again)
    r = runProgram("xvfb-run", args);
  return r;
}

RunResult runProgram(const std::string& exe, const std::vector<std::string>& args, const std::string& extraEnv) {
  TempDir tmp;
  std::string cmd = extraEnv.empty() ? "" : extraEnv + " ";
  cmd += quote(exe);
  for (const auto& a : args) cmd += " " + quote(a);
  cmd += " >" + quote((tmp.path() / "out").string()) + " 2>" + quote((tmp.path() / "err").string()) + " </dev/null";
  const int status = std::system(cmd.c_str());
  RunResult r;
  r.exitCode = WIFEXITED(status) ? WEXITSTATUS(status) : 128 + (WIFSIGNALED(status) ? WTERMSIG(status) : 0);
  r.out = slurp(tmp.path() / "out");
  r.err = slurp(tmp.path() / "err");
  return r;
}

std::string noGiantAllocation(int megabytes) {
#if defined(__SANITIZE_ADDRESS__)
  return fmt::format("export ASAN_OPTIONS=\"$ASAN_OPTIONS:max_allocation_size_mb={}:allocator_may_return_null=1\";",
                     megabytes);
#elif defined(__SANITIZE_THREAD__)
  return fmt::format("export TSAN_OPTIONS=\"$TSAN_OPTIONS:max_allocation_size_mb={}:allocator_may_return_null=1\";",
                     megabytes);
#else
  return fmt::format("ulimit -v {};", int64_t{megabytes} * 1000);
#endif
}

std::string deflated(const void* data, std::size_t n, bool gzip) {
  z_stream zs{};
  EXPECT_EQ(deflateInit2(&zs, 6, Z_DEFLATED, gzip ? 15 + 16 : 15, 8, Z_DEFAULT_STRATEGY), Z_OK);
  std::string out(deflateBound(&zs, static_cast<uLong>(n)) + 64, '\0');
  zs.next_in = static_cast<Bytef*>(const_cast<void*>(data));
  zs.avail_in = static_cast<uInt>(n);
  zs.next_out = reinterpret_cast<Bytef*>(out.data());
  zs.avail_out = static_cast<uInt>(out.size());
  EXPECT_EQ(deflate(&zs, Z_FINISH), Z_STREAM_END);
  out.resize(zs.total_out);
  deflateEnd(&zs);
  return out;
}

std::string sha256(const fs::path& p) {
  const std::string cmd = "sha256sum " + quote(p.string()) + " 2>/dev/null";
  std::FILE* f = popen(cmd.c_str(), "r");
  if (!f) return "popen failed";
  char buf[65] = {};
  const std::size_t n = std::fread(buf, 1, 64, f);
  pclose(f);
  return n == 64 ? std::string(buf, 64) : "missing";
}

std::map<std::string, std::string> readManifest(const fs::path& p) {
  std::map<std::string, std::string> m;
  std::ifstream in(p);
  std::string h, k;
  while (in >> h >> k) m[k] = h;
  return m;
}


std::string nrrdValueHash(const fs::path& file) {
  std::ifstream in(file, std::ios::binary);
  if (!in) return "missing";
  const std::string bytes((std::istreambuf_iterator<char>(in)), {});
  const std::size_t end = bytes.find("\n\n");
  if (end == std::string::npos) return "no NRRD header";
  std::istringstream header(bytes.substr(0, end + 1));
  std::string line, text, encoding;
  while (std::getline(header, line)) {
    if (line.rfind("encoding:", 0) == 0) encoding = line.substr(line.find(':') + 1);
    else text += line + "\n";
  }
  text += "\n";
  const std::string payload = bytes.substr(end + 2);
  if (encoding == " raw") {
    text += payload;
  } else if (encoding == " gzip") {
    z_stream zs{};
    if (inflateInit2(&zs, 15 + 16) != Z_OK) return "zlib failed";
    zs.next_in = reinterpret_cast<Bytef*>(const_cast<char*>(payload.data()));
    zs.avail_in = static_cast<uInt>(payload.size());
    std::vector<char> chunk(1 << 20);
    int rc = Z_OK;
    while (rc == Z_OK) {
      zs.next_out = reinterpret_cast<Bytef*>(chunk.data());
      zs.avail_out = static_cast<uInt>(chunk.size());
      rc = inflate(&zs, Z_NO_FLUSH);
      text.append(chunk.data(), chunk.size() - zs.avail_out);
    }
    inflateEnd(&zs);
    if (rc != Z_STREAM_END) return "corrupt gzip payload";
  } else {
    return "unknown encoding" + encoding;
  }
  TempDir tmp;
  const fs::path scratch = tmp / "values.bin";
  std::ofstream(scratch, std::ios::binary) << text;
  return sha256(scratch);
}

}  // namespace lhvis::test
