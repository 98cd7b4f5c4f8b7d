#pragma once
// Connected components of a label volume: thesis chapter 6's remedy for objects with the same LH
// values that lie apart in space ("a possible improvement could therefore be the introduction of
// region growing"). Each label's voxels are split into connected components; fragments below a
// minimum size give their voxels to the neighbouring component that touches them most.
#include <cstdint>
#include <span>
#include <vector>

#include "core/progress.hpp"
#include "core/vec.hpp"

namespace lhvis {

enum class Connectivity {
  Face6,   // voxels sharing a face
  Full26,  // voxels sharing a face, an edge or a corner
};

struct ComponentOptions {
  Connectivity connectivity = Connectivity::Full26;
  // Components with fewer voxels than this are absorbed: their voxels take the label of the
  // neighbouring component (of at least this size) with the most voxel contacts under the chosen
  // connectivity, ties to the one whose first voxel comes first; with no such neighbour they go
  // back to 0. One pass: absorbed fragments do not absorb each other. 0 or 1: none.
  int64_t minVoxels = 1;
};

struct ComponentLabels {
  Dims dims;
  // Per voxel, x fastest: 0 = none, else the new label 1..N. New labels are numbered by the first
  // voxel (in x-fastest order) of each component before absorption, so they do not depend on the
  // thread count.
  std::vector<uint16_t> labels;
  // Per new label, index 0 included (0 there): the input label its voxels had.
  std::vector<uint16_t> sourceLabel;
  // Per new label: its voxels, absorbed ones included; index 0: voxels left unlabelled.
  std::vector<int64_t> voxelCount;
};

// Splits each label of `labels` (0 = none, x fastest on `dims`) into connected components and
// absorbs the small ones (see ComponentOptions). Deterministic for any thread count.
// Throws InputError when a side of dims is < 1, labels.size() != dims.count() or minVoxels < 0;
// Error when more than 65535 components remain (raise minVoxels) or the volume has more runs of
// equal labels than 2^31 - 1; CancelledError when ctx's token is set.
ComponentLabels splitComponents(const Dims& dims, std::span<const uint16_t> labels, const ComponentOptions& options = {},
                                const TaskContext& ctx = {});

// Objects joined by a neck one voxel thin (issue 13: a specimen resting on its holder, their
// blurred boundaries touching): each component of c named in `objects` whose voxels, eroded by one
// voxel (a voxel stays where all of its 26 neighbours inside the volume are of the component; the
// outside counts as the component's, so an object keeps its cut by the volume's faces), fall into
// two or more 26-connected pieces of at least minVoxels voxels (smaller fragments absorbed as
// splitComponents absorbs them) is split: each of its voxels takes the piece nearest to it within
// the component (breadth first in 26-connected steps from every piece at once, the pieces' voxels
// queued in x-fastest order; the first to reach a voxel takes it). The largest piece keeps the
// component's label (ties: the first), the others get new labels after c's, in the order of their
// first voxels, with c.sourceLabel and c.voxelCount extended. Returns how many labels were added.
// Deterministic for any thread count. Throws Error past 65535 labels, CancelledError when ctx's
// token is set.
int splitAtNecks(ComponentLabels& c, std::span<const uint16_t> objects, int64_t minVoxels, const TaskContext& ctx = {});

}  // namespace lhvis
