#pragma once
// The diagnostic plots of the session's results: the bandwidth sweep (cluster counts against the
// bandwidth) and the profile of one voxel's LH paths (f, |grad f| and f'' along both paths,
// thesis figure 4.4).
#include <string>
#include <vector>

#include "analysis/lh.hpp"
#include "core/image.hpp"
#include "core/volume.hpp"
#include "session/session.hpp"

namespace lhvis {

// Clusters and boundaries against the bandwidth (in % of the histogram side). Expects at least
// one point.
Image8 plotBandwidthSweep(const std::vector<SweepPoint>& points, const std::string& title);

// f, |grad f| and f'' (sampled from d2, f'' per voxel on geometry's grid) along the trace's two
// paths, against the signed path length in voxels of the smallest spacing (L side negative).
// Expects a trace with its paths recorded.
Image8 plotTraceProfile(const LhTrace& trace, const FloatField& d2, const Geometry& geometry, const std::string& title);

}  // namespace lhvis
