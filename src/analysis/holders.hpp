#pragma once
// Holders (issue 13): the objects of a label map that run through the volume (a tube, a rod, a
// table), their test, and their split at necks one voxel thin. The public entries are
// classification.hpp's separateHolders and mayHaveHolders; labelVoxels' split path uses the two
// below.
#include <cstdint>
#include <vector>

#include "analysis/classification.hpp"
#include "analysis/components.hpp"

namespace lhvis {

// Marks info[l - 1].holder for every label l of `labels` (x fastest on d) that runs through the
// volume along an axis (the rule in holders.cpp); info holds the labels' counts and extents.
void markHolders(const std::vector<uint16_t>& labels, const Dims& d, std::vector<LabelInfo>& info);

// The objects of comp (one per component, its cluster the source label's), with their counts,
// extents and which are holders.
std::vector<LabelInfo> objectsOf(const ComponentLabels& comp, const Dims& dims);

// ClassificationOptions::splitHolderNecks: the boundary holders among objects (of comp) split at
// their necks one voxel thin (splitAtNecks), so that a specimen resting on its holder, their
// blurred boundaries touching, is tested apart from it. Whether any was split (objects are then
// stale). The callers check the option.
bool splitHolderNecks(const Classification& c, ComponentLabels& comp, const std::vector<LabelInfo>& objects, const TaskContext& ctx);

}  // namespace lhvis
