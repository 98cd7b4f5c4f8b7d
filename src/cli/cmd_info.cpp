// `lhvis info VOLUME`: what a volume is, as text or JSON.
#include <cmath>
#include <cstdio>
#include <iostream>

#include <nlohmann/json.hpp>

#include "analysis/edge_width.hpp"
#include "analysis/pipeline.hpp"
#include "analysis/intensity_histogram.hpp"
#include "cli/cli_common.hpp"
#include "cli/commands.hpp"

namespace lhvis::cli {
namespace {

struct InfoOptions {
  InputOptions input;
  bool json = false;
  int bins = 64;
};

std::string fmtNum(double v) { return fmt::format("{:.6g}", v); }

void runInfo(const InfoOptions& o) {
  ReadReport report;
  const Volume v = readVolume(o.input.path, readOptions(o.input), &report);
  const Geometry& g = v.geometry();
  const ValueRange r = v.range();
  const IntensityHistogram h = computeIntensityHistogram(v, o.bins);
  // The resolution per axis (the matched kernel's measurement, edge_width.hpp), and the kernel
  // `lhvis analyze` would use by default (--kernel-units auto; equal spacing is never narrowed).
  const auto [z0, z1] = edgeWidthBlock(g.dims);
  const EdgeWidths widths = measureEdgeWidths(v, z0, z1);
  // The kernel `lhvis analyze` would use by default: matched to the axes' widths on thick slices,
  // widened to a blurrier point spread on equal spacing (lhOptionsFor's).
  std::optional<PointSpread> analysed;
  const DerivativeOptions kernel = lhOptionsFor(v, AnalysisOptions{}, nullptr, &analysed).derivatives;
  // The same block through the analysis' Gaussian (measurePointSpread): right on noisy and wide
  // edges, no reading on thin walls. The analysis' own measurement (the block despiked) where it
  // made one, so that it is not made twice; on thick slices, where it makes none, the block as read.
  const PointSpread spread = analysed ? *analysed : measurePointSpread(v, z0, z1);
  auto spreadAxis = [&](int a) { return spread.edges[static_cast<std::size_t>(a)] >= kMinEdgeSamples; };
  double sigma[3];
  for (int a = 0; a < 3; ++a) sigma[a] = kernel.forAxis(g.spacing, a).sigma;
  auto measured = [&](int a) { return axisMeasured(widths, a); };
  if (o.json) {
    nlohmann::ordered_json j;
    j["file"] = o.input.path;
    j["format"] = report.format;
    j["dims"] = {g.dims.x, g.dims.y, g.dims.z};
    j["voxel_type"] = std::string(toString(v.type()));
    j["spacing"] = {g.spacing.x, g.spacing.y, g.spacing.z};
    j["origin"] = {g.origin.x, g.origin.y, g.origin.z};
    j["direction"] = nlohmann::json::array();
    for (int c = 0; c < 3; ++c) {
      const Vec3d col = g.direction.column(c);
      j["direction"].push_back({col.x, col.y, col.z});
    }
    j["axis_codes"] = axisCodes(g.direction);
    j["oblique"] = isOblique(g.direction);
    j["range"] = {r.min, r.max};
    j["mean"] = h.mean;
    j["histogram"] = {{"min", h.min}, {"max", h.max}, {"counts", h.counts}};
    j["edge_widths_voxels"] = nlohmann::json::array();
    for (int a = 0; a < 3; ++a)
      j["edge_widths_voxels"].push_back(measured(a) ? nlohmann::ordered_json(widths.sigma[static_cast<std::size_t>(a)])
                                                    : nlohmann::ordered_json());
    j["point_spread_voxels"] = spread.measured() ? nlohmann::ordered_json(spread.sigma) : nlohmann::ordered_json();
    j["point_spread_axes_voxels"] = nlohmann::json::array();
    for (int a = 0; a < 3; ++a)
      j["point_spread_axes_voxels"].push_back(spreadAxis(a) ? nlohmann::ordered_json(spread.axis[static_cast<std::size_t>(a)])
                                                            : nlohmann::ordered_json());
    j["kernel_sigma_voxels"] = {sigma[0], sigma[1], sigma[2]};
    j["notes"] = report.notes;
    std::cout << j.dump(2) << "\n";
    return;
  }
  std::string out;
  out += fmt::format("file:         {}\n", o.input.path);
  out += fmt::format("format:       {}\n", report.format);
  out += fmt::format("dimensions:   {} x {} x {}  ({} voxels)\n", g.dims.x, g.dims.y, g.dims.z, g.dims.count());
  out += fmt::format("voxel type:   {}  ({:.1f} MiB in memory)\n", toString(v.type()), v.byteSize() / 1048576.0);
  out += fmt::format("spacing:      {} x {} x {} mm\n", fmtNum(g.spacing.x), fmtNum(g.spacing.y), fmtNum(g.spacing.z));
  out += fmt::format("origin:       {} {} {} mm\n", fmtNum(g.origin.x), fmtNum(g.origin.y), fmtNum(g.origin.z));
  out += fmt::format("orientation:  {}{} (axes i, j, k point toward; world LPS)\n", axisCodes(g.direction),
                     isOblique(g.direction) ? ", oblique" : "");
  for (int c = 0; c < 3; ++c) {
    const Vec3d col = g.direction.column(c);
    out += fmt::format("  axis {}:     ({:+.4f}, {:+.4f}, {:+.4f})\n", "ijk"[c], col.x, col.y, col.z);
  }
  out += fmt::format("value range:  {} .. {}\n", fmtNum(r.min), fmtNum(r.max));
  out += fmt::format("mean:         {}\n", fmtNum(h.mean));
  auto width = [&](int a) {
    if (widths.edges[static_cast<std::size_t>(a)] < kMinEdgeSamples) return std::string("-");
    return measured(a) ? fmt::format("{:.2f}", widths.sigma[static_cast<std::size_t>(a)]) : std::string("sharp");
  };
  out += fmt::format("edge widths:  {} x {} x {} voxels (point spread sigma of the strongest edges; sharp: within a sample; "
                     "-: too few edges)\n",
                     width(0), width(1), width(2));
  auto spreadText = [&](int a) {
    return spreadAxis(a) ? fmt::format("{:.2f}", spread.axis[static_cast<std::size_t>(a)]) : std::string("-");
  };
  out += fmt::format("point spread: {} (per axis {} x {} x {}; through a Gaussian of sigma 1, robust to noise; "
                     "an axis reads 0 on thin walls, - with too few edges)\n",
                     spread.measured() ? fmt::format("{:.2f} voxels", spread.sigma) : std::string("not measured"), spreadText(0),
                     spreadText(1), spreadText(2));
  out += fmt::format("kernel:       sigma {} x {} x {} voxels (lhvis analyze's default: --kernel-units auto, the kernel from the spread)\n", fmtNum(sigma[0]),
                     fmtNum(sigma[1]), fmtNum(sigma[2]));
  for (const auto& n : report.notes) out += fmt::format("note:         {}\n", n);
  out += fmt::format("histogram ({} bins, bar length ~ log count):\n", h.counts.size());
  uint64_t maxCount = 1;
  for (auto c : h.counts) maxCount = std::max(maxCount, c);
  const double w = h.binWidth();
  for (std::size_t b = 0; b < h.counts.size(); ++b) {
    const uint64_t c = h.counts[b];
    const int len = c == 0 ? 0 : 1 + static_cast<int>(39.0 * std::log1p(double(c)) / std::log1p(double(maxCount)));
    out += fmt::format("  {:>10} .. {:<10} {:>10} {}\n", fmtNum(h.min + b * w), fmtNum(h.min + (b + 1) * w), c,
                       std::string(static_cast<std::size_t>(len), '#'));
  }
  std::cout << out;
}

}  // namespace

void addInfoCommand(CLI::App& app) {
  auto opts = std::make_shared<InfoOptions>();
  CLI::App* cmd = app.add_subcommand("info", "Describe a volume: dimensions, type, spacing, orientation, range, histogram, edge widths per axis");
  addInputOptions(cmd, opts->input);
  cmd->add_flag("--json", opts->json, "Print JSON for scripts");
  cmd->add_option("--bins", opts->bins, "Histogram bins")->check(CLI::Range(1, 4096))->capture_default_str();
  cmd->callback([opts] { runInfo(*opts); });
}

}  // namespace lhvis::cli
