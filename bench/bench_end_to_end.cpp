// A scan from file to picture as a user runs it (issue 11): `lhvis analyze` and `lhvis render --tf
// auto`, each in a fresh process, on realistic sizes, with every stage's seconds (report.json), the
// peak resident memory (wait4's rusage of the child), the bytes written, and in the same run the
// peers a user would otherwise reach for:
//   - reading: ITK's own reader on one thread (for DICOM, itk::GDCMSeriesFileNames and
//     itk::ImageSeriesReader, what lhvis used before; for files, itk::ImageFileReader);
//   - writing: `gzip -1` and Python's zlib (level 1) on the same bytes as lh.nrrd's payload, against
//     lhvis writing lh.nrrd gzip-encoded (--field-encoding gzip) and raw (the default).
//
// Runs per data set: analyze --no-cache (cold: nothing cached, the target's case), analyze with an
// empty cache (cold, storing), analyze again (warm), render --tf auto twice (the first after
// analyze, then again), analyze with --field-encoding gzip (warm: only the writing differs).
//
//   bench_end_to_end [--sets vs_t1_dicom,lidc2,bonsai,ct512x300,ct512] [--lhvis PATH] [--work DIR]
//
// ct512x300 and ct512 are the nested CT phantom (int16, Hounsfield units) at 512 x 512 x 300 (the
// issue's 72 M-voxel CT) and 512^3, written once into the work folder. Targets for ct512x300 on the
// 2-core development machine: analyze cold <= 6 s, render warm <= 1.5 s, peak <= 12 x input.
#include <sys/resource.h>
#include <sys/wait.h>
#include <unistd.h>

#include <chrono>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <map>
#include <sstream>
#include <string>
#include <vector>

#include <fmt/format.h>
#include <itkGDCMImageIO.h>
#include <itkGDCMSeriesFileNames.h>
#include <itkImage.h>
#include <itkImageFileReader.h>
#include <itkImageSeriesReader.h>
#include <itkMetaImageIO.h>
#include <itkNiftiImageIO.h>
#include <itkNrrdImageIO.h>
#include <itkMultiThreaderBase.h>
#include <nlohmann/json.hpp>

#include "bench_support.hpp"

namespace fs = std::filesystem;

namespace {

double now() { return std::chrono::duration<double>(std::chrono::steady_clock::now().time_since_epoch()).count(); }

struct Run {
  int rc = -1;
  double seconds = 0;
  double peakMiB = 0;
};

// Runs argv in a fresh process (stdout and stderr to log), with extra environment variables.
Run runChild(const std::vector<std::string>& argv, const std::map<std::string, std::string>& env, const fs::path& log) {
  Run r;
  // The writeback of what earlier runs wrote would otherwise compete with this one (on 2 cores
  // it took a third of the CPU): each run starts on a quiet machine; its own writeback is not timed.
  std::fflush(stdout);  // else the child flushes a copy of what is buffered
  std::fflush(stderr);
  ::sync();
  const double t0 = now();
  const pid_t pid = fork();
  if (pid == 0) {
    for (const auto& [k, v] : env) setenv(k.c_str(), v.c_str(), 1);
    if (!std::freopen(log.c_str(), "w", stdout)) _exit(126);
    dup2(fileno(stdout), fileno(stderr));
    std::vector<char*> args;
    for (const auto& a : argv) args.push_back(const_cast<char*>(a.c_str()));
    args.push_back(nullptr);
    execv(args[0], args.data());
    _exit(127);
  }
  int status = 0;
  rusage u{};
  if (pid < 0 || wait4(pid, &status, 0, &u) < 0) return r;
  r.seconds = now() - t0;
  r.rc = WIFEXITED(status) ? WEXITSTATUS(status) : 128 + WTERMSIG(status);
  r.peakMiB = static_cast<double>(u.ru_maxrss) / 1024.0;
  return r;
}

uint64_t bytesIn(const fs::path& dir) {
  uint64_t n = 0;
  for (const auto& e : fs::recursive_directory_iterator(dir))
    if (e.is_regular_file()) n += e.file_size();
  return n;
}

nlohmann::json readJson(const fs::path& p) {
  std::ifstream in(p);
  if (!in) return {};
  return nlohmann::json::parse(in, nullptr, false);
}

// ITK's reader on one thread: seconds, or a negative number.
double itkReadSeconds(const fs::path& input) {
  itk::MultiThreaderBase::SetGlobalDefaultNumberOfThreads(1);
  using Image = itk::Image<float, 3>;
  const double t0 = now();
  try {
    if (fs::is_directory(input)) {
      auto names = itk::GDCMSeriesFileNames::New();
      names->SetUseSeriesDetails(true);
      names->SetDirectory(input.string());
      const auto ids = names->GetSeriesUIDs();
      if (ids.empty()) return -1;
      auto reader = itk::ImageSeriesReader<Image>::New();
      reader->SetImageIO(itk::GDCMImageIO::New());
      reader->SetFileNames(names->GetFileNames(ids.front()));
      reader->Update();
    } else {
      auto reader = itk::ImageFileReader<Image>::New();
      reader->SetFileName(input.string());
      // The IO named, as lhvis names it (no IO factories are registered in this program).
      const std::string ext = input.extension().string();
      if (ext == ".mha" || ext == ".mhd") reader->SetImageIO(itk::MetaImageIO::New());
      else if (ext == ".nrrd" || ext == ".nhdr") reader->SetImageIO(itk::NrrdImageIO::New());
      else reader->SetImageIO(itk::NiftiImageIO::New());
      reader->Update();
    }
  } catch (const std::exception&) {
    return -1;
  }
  return now() - t0;
}

// The payload of a raw-encoded NRRD (after the header's blank line) into out.
bool extractPayload(const fs::path& nrrd, const fs::path& out) {
  std::ifstream in(nrrd, std::ios::binary);
  std::string line;
  while (std::getline(in, line))
    if (line.empty()) break;
  if (!in) return false;
  std::ofstream o(out, std::ios::binary);
  o << in.rdbuf();
  return static_cast<bool>(o);
}

double shellSeconds(const std::string& cmd) {
  const double t0 = now();
  const int rc = std::system(cmd.c_str());
  return rc == 0 ? now() - t0 : -1;
}

std::string secs(double s) { return s < 0 ? "n/a" : fmt::format("{:.2f}", s); }
std::string mib(double m) { return fmt::format("{:.0f}", m); }

struct DataSet {
  std::string name;
  fs::path input;
  std::string phantomSize;  // non-empty: generate the int16 nested phantom at this size
};

}  // namespace

int main(int argc, char** argv) {
  std::string sets = "vs_t1_dicom,lidc2,bonsai,ct512x300,ct512";
  std::string lhvis = std::string(LHVIS_SOURCE_DIR) + "/build/release/src/lhvis";
  fs::path work = fs::temp_directory_path() / "lhvis_bench_end_to_end";
  for (int i = 1; i + 1 < argc; i += 2) {
    const std::string a = argv[i];
    if (a == "--sets") sets = argv[i + 1];
    else if (a == "--lhvis") lhvis = argv[i + 1];
    else if (a == "--work") work = argv[i + 1];
    else {
      std::fprintf(stderr, "usage: bench_end_to_end [--sets a,b] [--lhvis PATH] [--work DIR]\n");
      return 2;
    }
  }
  const fs::path data = fs::path(LHVIS_SOURCE_DIR) / ".." / "shared" / "data";
  const std::vector<DataSet> all = {
      {"vs_t1_dicom", data / "vs_t1_mri_dicom" / "dicom", ""},
      {"lidc2", data / "lidc2_chest_ct" / "LIDC2.mha", ""},
      {"bonsai", data / "bonsai" / "bonsai_256x256x256_uint8.nhdr", ""},
      {"ct512x300", work / "ct512x300.nrrd", "512,512,300"},
      {"ct512", work / "ct512.nrrd", "512,512,512"},
  };
  fs::create_directories(work);
  const fs::path log = work / "child.log";
  std::printf("lhvis: %s\nwork folder: %s\n\n", lhvis.c_str(), work.c_str());

  std::vector<std::string> stageRows, runRows, peerRows;
  for (const DataSet& ds : all) {
    if (("," + sets + ",").find("," + ds.name + ",") == std::string::npos) continue;
    if (!ds.phantomSize.empty() && !fs::exists(ds.input)) {
      const Run g = runChild({lhvis, "phantom", "--kind", "nested", "--type", "int16", "--size", ds.phantomSize, "-o",
                              ds.input.string(), "--quiet"},
                             {}, log);
      if (g.rc != 0) {
        std::printf("%s: could not write the phantom (see %s)\n", ds.name.c_str(), log.c_str());
        continue;
      }
    }
    if (!fs::exists(ds.input)) {
      std::printf("%s: skipped, %s not found (../shared/data is absent)\n", ds.name.c_str(), ds.input.c_str());
      continue;
    }
    std::fprintf(stderr, "%s ...\n", ds.name.c_str());
    const fs::path out = work / ("out_" + ds.name), cache = work / ("cache_" + ds.name);
    fs::remove_all(out);
    fs::remove_all(cache);
    const std::map<std::string, std::string> env = {{"LHVIS_CACHE_DIR", cache.string()}};
    auto analyze = [&](std::vector<std::string> extra) {
      std::vector<std::string> a = {lhvis, "analyze", ds.input.string(), "-o", out.string(), "--quiet"};
      a.insert(a.end(), extra.begin(), extra.end());
      return runChild(a, env, log);
    };
    const Run cold = analyze({"--no-cache"});
    if (cold.rc != 0) {
      std::printf("%s: lhvis analyze failed (exit %d, see %s)\n", ds.name.c_str(), cold.rc, log.c_str());
      continue;
    }
    const nlohmann::json report = readJson(out / "report.json");
    const uint64_t written = bytesIn(out);
    const auto& in = report["input"];
    const auto dims = in["dims"];
    const double voxels = dims[0].get<double>() * dims[1].get<double>() * dims[2].get<double>();
    const std::string type = in["voxel_type"].get<std::string>();
    const double voxelBytes = type == "uint8" || type == "int8" ? 1 : type == "float32" || type == "uint32" || type == "int32" ? 4 : 2;
    const double inputMiB = voxels * voxelBytes / (1024.0 * 1024.0);
    const Run storing = analyze({});
    const Run warm = analyze({});
    const Run render1 = runChild({lhvis, "render", ds.input.string(), "--tf", "auto", "-o", (work / (ds.name + ".png")).string(), "--quiet"}, env, log);
    const Run render2 = runChild({lhvis, "render", ds.input.string(), "--tf", "auto", "-o", (work / (ds.name + ".png")).string(), "--quiet"}, env, log);
    // The stages of the cold run.
    const auto& t = report["timings_s"];
    const auto& peak = report["peak_resident_mib"];
    auto stage = [&](const char* k) { return t.contains(k) ? t[k].get<double>() : -1.0; };
    auto stagePeak = [&](const char* k) { return peak.contains(k) ? mib(peak[k].get<double>()) : std::string("n/a"); };
    std::string row = fmt::format("| {} | {}x{}x{} {} | {:.0f} |", ds.name, dims[0].get<int>(), dims[1].get<int>(),
                                  dims[2].get<int>(), type, inputMiB);
    for (const char* k : {"read", "derivatives", "second_derivative", "lh", "histogram", "labels", "write"})
      row += fmt::format(" {} ({}) |", secs(stage(k)), stagePeak(k));
    stageRows.push_back(row);
    runRows.push_back(fmt::format("| {} | {} | {} | {:.1f}x | {} | {} | {} | {} | {:.0f} |", ds.name, secs(cold.seconds),
                                  mib(cold.peakMiB), cold.peakMiB / inputMiB, secs(storing.seconds), secs(warm.seconds),
                                  render1.rc == 0 ? secs(render1.seconds) : "failed",
                                  render2.rc == 0 ? secs(render2.seconds) : "failed",
                                  static_cast<double>(written) / (1024.0 * 1024.0)));
    // Peers: reading with ITK on one thread; writing lh.nrrd's bytes with gzip -1 and Python's zlib.
    const double itkRead = itkReadSeconds(ds.input);
    const fs::path payload = work / "lh_payload.bin";
    double lhRaw = -1, lhGzip = -1, gzip1 = -1, pyZlib = -1;
    const auto& files = t["write_files"];
    if (files.contains("lh.nrrd")) lhRaw = files["lh.nrrd"].get<double>();
    if (extractPayload(out / "lh.nrrd", payload)) {
      gzip1 = shellSeconds(fmt::format("gzip -1 -c '{}' > /dev/null", payload.string()));
      const std::string py = lhvis::bench::commandOutput(fmt::format(
          "/usr/bin/python3 -c \"import sys,time,zlib; d=open(sys.argv[1],'rb').read(); t=time.time(); "
          "zlib.compress(d,1); print(time.time()-t)\" '{}' 2>/dev/null",
          payload.string()));
      if (!py.empty()) pyZlib = std::atof(py.c_str());
    }
    const double payloadMiB = fs::exists(payload) ? static_cast<double>(fs::file_size(payload)) / (1024.0 * 1024.0) : 0;
    fs::remove(payload);
    const Run gz = analyze({"--field-encoding", "gzip"});
    const nlohmann::json gzReport = readJson(out / "report.json");
    if (gz.rc == 0 && gzReport["timings_s"]["write_files"].contains("lh.nrrd"))
      lhGzip = gzReport["timings_s"]["write_files"]["lh.nrrd"].get<double>();
    const double readSeconds = stage("read");
    peerRows.push_back(fmt::format("| {} | {} | {} | {} | {:.0f} | {} | {} | {} | {} | {} |", ds.name, secs(readSeconds),
                                   secs(itkRead), itkRead > 0 && readSeconds > 0 ? fmt::format("{:.1f}x", itkRead / readSeconds) : "n/a",
                                   payloadMiB, secs(lhRaw), secs(lhGzip), secs(gzip1), secs(pyZlib),
                                   lhGzip > 0 && gzip1 > 0 ? fmt::format("{:.1f}x", gzip1 / lhGzip) : "n/a"));
    fs::remove_all(cache);
  }

  std::printf("## Whole commands (a fresh process each; seconds, peak resident MiB)\n\n");
  std::printf("| data | analyze cold (--no-cache) | peak MiB | peak / input | analyze, empty cache | analyze, warm cache | "
              "render --tf auto, first | render again | MiB written |\n|---|---|---|---|---|---|---|---|---|\n");
  for (const auto& r : runRows) std::printf("%s\n", r.c_str());
  std::printf("\n## Stages of analyze --no-cache (seconds (peak MiB at the stage's end), report.json)\n\n");
  std::printf("| data | dims | input MiB | read | derivatives | f'' | LH | histograms | labels | write |\n"
              "|---|---|---|---|---|---|---|---|---|---|\n");
  for (const auto& r : stageRows) std::printf("%s\n", r.c_str());
  std::printf("\n## Peers on the same input and bytes (seconds)\n\n");
  std::printf("| data | lhvis read | ITK read, 1 thread | ITK / lhvis | lh payload MiB | lhvis lh.nrrd raw | lhvis lh.nrrd gzip | "
              "gzip -1 | Python zlib 1 | gzip -1 / lhvis gzip |\n|---|---|---|---|---|---|---|---|---|---|\n");
  for (const auto& r : peerRows) std::printf("%s\n", r.c_str());
  std::printf("\nTargets for ct512x300 (2 cores): analyze cold <= 6 s, render --tf auto warm <= 1.5 s, peak <= 12x input.\n");
  return 0;
}
