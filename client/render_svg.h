#ifndef ERPO_CLIENT_RENDER_SVG_H_
#define ERPO_CLIENT_RENDER_SVG_H_

#include <string>

#include "absl/status/statusor.h"
#include "absl/types/span.h"
#include "client/render_map.h"
#include "envs/environment.h"

namespace erpo::client {

// The same picture as RenderGreedyMap (render_text.h) as one SVG 1.1 document (UTF-8, no XML
// declaration: it starts with "<svg"), for a browser. Pure: no I/O. `title` is drawn above the
// map, one line per '\n'-separated line (the first larger); the caller puts the environment,
// the policy and its return there. Cells are squares coloured by kind (floor, wall, hole, lava,
// cliff, goal; start cells outlined), sized so the map is about 800 px on its longer side
// (48 px a cell at most, 1 at least). Each free cell gets one <use class="arrow"> of an arrow
// shape (Minigrid: a <circle class="stay"> where the policy never moves forward); Taxi draws
// its dividers as thick lines, labels the depots R G Y B, marks the view's passenger and
// destination, and writes pickup and dropoff as the letters P and D. Below cells of 6 px the
// arrows would be specks and are left out (a line under the title says so). A legend below the
// map names what it shows. `options.color` is ignored (the picture always has colours). Fails
// as RenderGreedyMap does.
absl::StatusOr<std::string> RenderGreedyMapSvg(const envs::Environment& env,
                                               absl::Span<const int> greedy_actions,
                                               const RenderOptions& options,
                                               const std::string& title);

}  // namespace erpo::client

#endif  // ERPO_CLIENT_RENDER_SVG_H_
