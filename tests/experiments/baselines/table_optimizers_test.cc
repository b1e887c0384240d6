#include "experiments/baselines/table_optimizers.h"

#include <cmath>
#include <vector>

#include "absl/types/span.h"
#include "gtest/gtest.h"

namespace erpo::baselines {
namespace {

TEST(SparseGradientTest, AccumulatesTracksTouchedEntriesAndClearsThem) {
  SparseGradient g(5);
  g.Add(3, 1.0);
  g.Add(1, 0.0);  // touched with a zero value still counts
  g.Add(3, 2.0);
  EXPECT_EQ(g.value(3), 3.0);
  EXPECT_EQ(std::vector<int64_t>(g.indices().begin(), g.indices().end()),
            (std::vector<int64_t>{3, 1}));
  EXPECT_EQ(g.Norm(), 3.0);
  g.Clear();
  EXPECT_TRUE(g.indices().empty());
  EXPECT_EQ(g.value(3), 0.0);
  g.Add(3, 1.0);
  EXPECT_EQ(g.value(3), 1.0);
}

TEST(SparseGradientTest, ClipGradientNormScalesLikeTorch) {
  SparseGradient g(4);
  g.Add(0, 3.0);
  g.Add(2, 4.0);
  EXPECT_EQ(ClipGradientNorm(g, 10.0), 5.0);  // under the limit: untouched
  EXPECT_EQ(g.value(0), 3.0);
  EXPECT_EQ(ClipGradientNorm(g, 1.0), 5.0);
  EXPECT_NEAR(g.value(0), 3.0 / (5.0 + 1e-6), 1e-15);
  EXPECT_NEAR(g.value(2), 4.0 / (5.0 + 1e-6), 1e-15);
}

// Dense torch.optim.Adam on one scalar, written from its documented update.
struct ReferenceAdam {
  double lr, eps, m = 0, v = 0;
  int t = 0;
  void Step(double& param, double g) {
    ++t;
    m = 0.9 * m + 0.1 * g;
    v = 0.999 * v + 0.001 * g * g;
    const double m_hat = m / (1 - std::pow(0.9, t));
    const double v_hat = v / (1 - std::pow(0.999, t));
    param -= lr * m_hat / (std::sqrt(v_hat) + eps);
  }
};

TEST(SparseAdamTest, AnEntryTouchedEveryStepFollowsDenseAdamAndOthersStayPut) {
  SparseAdam adam(3, {.learning_rate = 0.01, .eps = 1e-5});
  ReferenceAdam reference{.lr = 0.01, .eps = 1e-5};
  std::vector<double> params = {1.0, 2.0, 3.0};
  double expected = 1.0;
  SparseGradient g(3);
  const double gradients[5] = {0.5, -0.2, 1e-3, 4.0, -4.0};
  for (int step = 0; step < 5; ++step) {
    g.Clear();
    g.Add(0, gradients[step]);
    if (step == 0) g.Add(2, 1.0);  // entry 2 only in the first step
    adam.Step(absl::MakeSpan(params), g);
    reference.Step(expected, gradients[step]);
    EXPECT_NEAR(params[0], expected, 1e-14) << "step " << step;
  }
  EXPECT_EQ(params[1], 2.0);  // never touched
  // Touched once, at step 1: the first Adam step moves by lr * g / (|g| + eps), then nothing.
  EXPECT_NEAR(params[2], 3.0 - 0.01 * 1.0 / (1.0 + 1e-5), 1e-14);
  EXPECT_EQ(adam.steps(), 5);
  EXPECT_NEAR(adam.first_moment(2), 0.1, 1e-15);  // sparse: not decayed since step 1
}

TEST(LazyRmspropTest, MatchesDenseRmspropWithGradientsOnSomeEntriesOnly) {
  constexpr double kLr = 0.01, kAlpha = 0.99, kEps = 1e-5;
  LazyRmsprop rmsprop(3, {.learning_rate = kLr, .alpha = kAlpha, .eps = kEps});
  std::vector<double> params = {1.0, -1.0, 0.5};
  std::vector<double> dense = params;
  std::vector<double> square_avg(3, 0.0);
  // Per step, the gradient of each entry; NaN means "not touched" (zero in the dense run).
  const double kNo = std::nan("");
  const double gradients[6][3] = {{1.0, kNo, 2.0}, {kNo, kNo, -1.0}, {0.5, 3.0, kNo},
                                  {kNo, kNo, kNo}, {kNo, -2.0, kNo}, {0.25, kNo, 1.0}};
  SparseGradient g(3);
  for (const auto& step : gradients) {
    g.Clear();
    for (int i = 0; i < 3; ++i) {
      if (!std::isnan(step[i])) g.Add(i, step[i]);
    }
    rmsprop.Step(absl::MakeSpan(params), g);
    for (int i = 0; i < 3; ++i) {  // torch.optim.RMSprop, dense, every entry every step
      const double grad = std::isnan(step[i]) ? 0.0 : step[i];
      square_avg[i] = kAlpha * square_avg[i] + (1 - kAlpha) * grad * grad;
      dense[i] -= kLr * grad / (std::sqrt(square_avg[i]) + kEps);
    }
    for (int i = 0; i < 3; ++i) {
      EXPECT_NEAR(params[i], dense[i], 1e-13) << i;
      EXPECT_NEAR(rmsprop.square_average(i), square_avg[i], 1e-15) << i;
    }
  }
}

}  // namespace
}  // namespace erpo::baselines
