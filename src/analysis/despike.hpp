#pragma once
// Isolated voxels replaced before the derivatives (issue 13, AnalysisOptions::despike).
//
// A voxel brighter than every one of its 26 neighbours by more than a threshold (or darker than
// every one by more) cannot come from a scanner whose point spread reaches its neighbours: a point
// object's blur would lift them too. Such spikes (a saturated or dead detector element, salt noise,
// the quality suite's sparse bright tail) are no boundary, but through the derivative kernel each
// gives its neighbours a halo of gradient whose LH paths run from the material around it up to the
// spike: the halo is labelled as a boundary of that material (on the suite's bright tails, most of
// the impurity of the tissue-bone and air-tissue labels). Despiking replaces each spike by the
// median of its neighbours, once, from the original values (no pass sees another's replacements),
// so that the result depends only on each voxel's 3x3x3 neighbourhood: the streamed analysis
// despikes each window and gets the in-core voxels wherever the neighbourhood lies in the window.
// The value range, the robust histogram range, the noise and the matched kernel's widths are
// taken from the original values; the gradients, the LH values and the labels from the despiked.
// At the volume's faces the neighbours outside it do not count.
#include <cstddef>
#include <cstdint>
#include <optional>
#include <string>

#include "core/volume.hpp"

namespace lhvis {

// The window v of a grid of dims `whole`, whose rows start at whole-grid row wy0 and slices at
// slice wz0 (x always whole), written to out (v's type and dims) with its spikes by `threshold`
// (intensity units, > 0) replaced; a voxel with a neighbour inside the grid but outside the window
// is copied as it is (its neighbourhood is unknown here). Returns the spikes replaced in
// whole-grid rows [cy0, cy1) and slices [cz0, cz1) of the window. Deterministic, any threads.
int64_t despikeWindow(const Volume& v, double threshold, std::byte* out, const Dims& whole, int64_t wy0, int64_t wz0,
                      int64_t cy0, int64_t cy1, int64_t cz0, int64_t cz1);

// The whole volume despiked: nothing where it has no spike by this threshold (or threshold <= 0),
// else a copy with them replaced; *count, when given, gets their number.
std::optional<Volume> despiked(const Volume& v, double threshold, int64_t* count = nullptr);

// One line for the user where voxels were replaced ("217 isolated voxels ... --despike 0: kept").
std::string despikeNote(int64_t spikes, double fraction);

}  // namespace lhvis
