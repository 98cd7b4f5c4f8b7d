// Preparing a transfer function again after a change of colours or of opacities that stay above
// zero reuses the empty-space maps (the viewer's click restyles the LH function): the result is
// the same, bit for bit, as preparing from scratch, and a change of what is transparent prepares
// from scratch.
#include <gtest/gtest.h>

#include "analysis/derivatives.hpp"
#include "core/phantom.hpp"
#include "render/renderer.hpp"

namespace lhvis {
namespace {

TransferFunction1D ramp(float opacity, float red) {
  TransferFunction1D tf;
  tf.points = {{0, {0, 0, 0, 0}}, {60, {0, 0, 0, 0}}, {120, {red, 0.5f, 0.3f, opacity}}, {255, {1, 1, 1, opacity}}};
  return tf;
}

void expectSameMaps(const PreparedTf& a, const PreparedTf& b) {
  EXPECT_EQ(a.brickDistance, b.brickDistance);
  EXPECT_EQ(a.cellMasks, b.cellMasks);
  EXPECT_EQ(a.occupiedLo, b.occupiedLo);
  EXPECT_EQ(a.occupiedHi, b.occupiedHi);
  EXPECT_EQ(a.bricksEmpty, b.bricksEmpty);
}

TEST(RenderPrepare, AColourOrOpacityChangeReusesTheEmptySpaceMapsAndDrawsTheSame) {
  PhantomOptions po;
  po.dims = {48, 48, 48};
  const Volume v = makePhantom(po);
  const GradientField g = computeGradient(v, DerivativeOptions{});
  const RenderScene scene(v, &g);
  RenderOptions ro;
  ro.width = ro.height = 48;
  const PreparedTf first = prepareTransferFunction(scene, TransferFunction{ramp(0.2f, 0.9f)}, ro);
  const TransferFunction changed{ramp(0.5f, 0.2f)};
  const PreparedTf reused = prepareTransferFunction(scene, changed, ro, &first);
  const PreparedTf fresh = prepareTransferFunction(scene, changed, ro);
  expectSameMaps(reused, fresh);
  EXPECT_EQ(reused.table.texels, fresh.table.texels);
  EXPECT_EQ(render(scene, OrbitCamera{}, reused, ro).image.pixels, render(scene, OrbitCamera{}, fresh, ro).image.pixels);
  // Opacity 0 where it was above: the maps change, and they are computed again.
  TransferFunction1D hidden = ramp(0.5f, 0.2f);
  hidden.points[1].value = 140;  // transparent up to 140 now (was 60): the tissue's bricks empty
  hidden.points[2].value = 180;
  const PreparedTf again = prepareTransferFunction(scene, TransferFunction{hidden}, ro, &first);
  const PreparedTf scratch = prepareTransferFunction(scene, TransferFunction{hidden}, ro);
  expectSameMaps(again, scratch);
  EXPECT_NE(again.bricksEmpty, first.bricksEmpty);
}

}  // namespace
}  // namespace lhvis
