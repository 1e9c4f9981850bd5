// PatchMatch stereo sweep for one reference view (see mapping/mvs.h for the
// method and papers). Every pixel carries a plane hypothesis: depth d along its
// ray and a normal n in the reference camera frame. Seen from the reference, the
// plane n . X = c (c = d n . ray) maps into a source view by the homography
// H = K_s (R + t n^T / c) K_r^-1, where X_s = R X_r + t (Hartley & Zisserman, 13.1).
#include <algorithm>
#include <array>
#include <cmath>

#include <tbb/blocked_range.h>
#include <tbb/parallel_for.h>

#include "mapping/mvs/internal.h"

namespace dnd::mvs_internal {

namespace {

constexpr float kInvalidCost = 2.0f;
constexpr float kOutsideViewCost = 1.0f;
constexpr int kMaxNeighbors = 16;

// splitmix64: a tiny, good, seedable generator; one per pixel and pass, so the
// result does not depend on the thread schedule.
struct PixelRng {
  uint64_t state;
  explicit PixelRng(uint64_t seed) : state(seed) {}
  uint64_t Next() {
    uint64_t z = (state += 0x9e3779b97f4a7c15ULL);
    z = (z ^ (z >> 30)) * 0xbf58476d1ce4e5b9ULL;
    z = (z ^ (z >> 27)) * 0x94d049bb133111ebULL;
    return z ^ (z >> 31);
  }
  float Uniform() { return static_cast<float>(Next() >> 40) * (1.0f / 16777216.0f); }  // [0, 1)
  float Symmetric() { return 2.0f * Uniform() - 1.0f; }                                  // [-1, 1)
};

uint64_t MixSeed(uint64_t a, uint64_t b) {
  PixelRng r(a ^ (b * 0xd1b54a32d192ed03ULL));
  return r.Next();
}

struct SourceView {
  const WorkingView* view;
  Eigen::Matrix3f R;   // src_from_ref rotation
  Eigen::Vector3f t;   // src_from_ref translation
  Eigen::Matrix3f K;   // src calibration
  Eigen::Matrix3f K_inv;
  // H = A + b m^T with A = K_s R K_r^-1, b = K_s t, m = K_r^-T n / c: the parts
  // that do not depend on the hypothesis are computed once.
  Eigen::Matrix3f A;
  Eigen::Vector3f b;
  const float* gray;
  int width, height, stride;
  const DepthNormalMap* prior = nullptr;  // for the geometric term
};

class Sweep {
 public:
  Sweep(const WorkingView& ref, const std::vector<const WorkingView*>& neighbors, const MvsOptions& options,
        uint64_t seed, const GeometricPrior* geometric)
      : ref_(ref), options_(options), seed_(seed) {
    width_ = ref.camera.width;
    height_ = ref.camera.height;
    K_ = ref.K.cast<float>();
    K_inv_ = ref.K_inv.cast<float>();
    min_depth_ = static_cast<float>(ref.min_depth);
    max_depth_ = static_cast<float>(ref.max_depth);
    const Rigid3d ref_from_world = ref.cam_from_world;
    const Eigen::Matrix3d R_ref = ref_from_world.RotationMatrix();
    for (size_t k = 0; k < neighbors.size() && k < kMaxNeighbors; ++k) {
      const WorkingView* s = neighbors[k];
      SourceView sv;
      sv.view = s;
      const Eigen::Matrix3d R_src = s->cam_from_world.RotationMatrix();
      // src_from_ref = src_from_world * world_from_ref.
      const Eigen::Matrix3d R = R_src * R_ref.transpose();
      const Eigen::Vector3d t = s->cam_from_world.translation - R * ref_from_world.translation;
      sv.R = R.cast<float>();
      sv.t = t.cast<float>();
      sv.K = s->K.cast<float>();
      sv.K_inv = s->K_inv.cast<float>();
      sv.A = sv.K * sv.R * K_inv_;
      sv.b = sv.K * sv.t;
      sv.gray = s->gray.ptr<float>();
      sv.width = s->gray.cols;
      sv.height = s->gray.rows;
      sv.stride = static_cast<int>(s->gray.step1());
      if (geometric && k < geometric->neighbor_maps.size()) sv.prior = geometric->neighbor_maps[k];
      sources_.push_back(sv);
    }
    if (geometric) {
      geom_weight_ = static_cast<float>(geometric->weight);
      geom_max_error_ = static_cast<float>(geometric->max_error_px);
    }
    min_texture_var_ = static_cast<float>(options.min_texture_std * options.min_texture_std);
    min_center_var_ = static_cast<float>(options.min_center_texture_std * options.min_center_texture_std);
    num_best_ = std::max(1, std::min<int>(options.num_best_views, static_cast<int>(sources_.size())));
    for (int dy = -options.window_radius; dy <= options.window_radius; dy += options.window_step)
      for (int dx = -options.window_radius; dx <= options.window_radius; dx += options.window_step)
        offsets_.emplace_back(static_cast<float>(dx), static_cast<float>(dy));
    PrecomputeReferenceWindows();
    depth_.assign(static_cast<size_t>(width_) * height_, 0.f);
    normal_.assign(static_cast<size_t>(width_) * height_, Eigen::Vector3f(0, 0, -1));
    cost_.assign(static_cast<size_t>(width_) * height_, kInvalidCost);
  }

  void Initialize(const DepthNormalMap* init) {
    tbb::parallel_for(tbb::blocked_range<int>(0, height_), [&](const tbb::blocked_range<int>& r) {
      for (int y = r.begin(); y < r.end(); ++y)
        for (int x = 0; x < width_; ++x) {
          const size_t i = Index(x, y);
          PixelRng rng(MixSeed(seed_, i * 4 + 3));
          float d = 0.f;
          Eigen::Vector3f n;
          if (init && init->depth.at<float>(y, x) > 0.f) {
            d = init->depth.at<float>(y, x);
            const cv::Vec3f nv = init->normal.at<cv::Vec3f>(y, x);
            n = Eigen::Vector3f(nv[0], nv[1], nv[2]);
          } else {
            d = RandomDepth(&rng);
            n = RandomNormal(x, y, &rng);
          }
          depth_[i] = d;
          normal_[i] = n;
          cost_[i] = Cost(x, y, d, n);
        }
    });
  }

  void Iterate(int iteration, int num_iterations) {
    // Perturbations shrink with the iterations (coarse search first, then polish).
    const float scale = std::pow(0.5f, static_cast<float>(iteration));
    const float depth_perturbation = 0.1f * scale;
    const float normal_perturbation = 0.35f * scale;  // ~20 degrees at first
    for (int color = 0; color < 2; ++color) {
      tbb::parallel_for(tbb::blocked_range<int>(0, height_), [&](const tbb::blocked_range<int>& r) {
        for (int y = r.begin(); y < r.end(); ++y)
          for (int x = (y + color) & 1; x < width_; x += 2) {
            PixelRng rng(MixSeed(seed_, (static_cast<uint64_t>(iteration * 2 + color) << 40) ^ Index(x, y)));
            Propagate(x, y);
            Refine(x, y, depth_perturbation, normal_perturbation, &rng);
          }
      });
    }
  }

  DepthNormalMap Result() const {
    DepthNormalMap out;
    out.depth = cv::Mat(height_, width_, CV_32FC1, cv::Scalar(0));
    out.normal = cv::Mat(height_, width_, CV_32FC3, cv::Scalar(0, 0, 0));
    out.cost = cv::Mat(height_, width_, CV_32FC1, cv::Scalar(kInvalidCost));
    for (int y = 0; y < height_; ++y)
      for (int x = 0; x < width_; ++x) {
        const size_t i = Index(x, y);
        const Eigen::Vector3f& n = normal_[i];
        out.depth.at<float>(y, x) = depth_[i];
        out.normal.at<cv::Vec3f>(y, x) = cv::Vec3f(n.x(), n.y(), n.z());
        out.cost.at<float>(y, x) = cost_[i];
      }
    return out;
  }

 private:
  size_t Index(int x, int y) const { return static_cast<size_t>(y) * width_ + x; }
  Eigen::Vector3f Ray(float x, float y) const { return K_inv_ * Eigen::Vector3f(x, y, 1.f); }

  float RandomDepth(PixelRng* rng) const {
    // Uniform in inverse depth: matches the pixel-disparity resolution.
    const float inv = 1.f / max_depth_ + rng->Uniform() * (1.f / min_depth_ - 1.f / max_depth_);
    return 1.f / inv;
  }

  Eigen::Vector3f RandomNormal(int x, int y, PixelRng* rng) const {
    // Uniform on the hemisphere facing the camera, limited to 80 degrees off the
    // ray: grazing planes cannot be matched anyway.
    const Eigen::Vector3f view = -Ray(static_cast<float>(x), static_cast<float>(y)).normalized();
    for (int attempt = 0; attempt < 16; ++attempt) {
      Eigen::Vector3f v(rng->Symmetric(), rng->Symmetric(), rng->Symmetric());
      const float len = v.norm();
      if (len > 1.f || len < 1e-3f) continue;
      v /= len;
      if (v.dot(view) < 0) v = -v;
      if (v.dot(view) > 0.17f) return v;
    }
    return view;
  }

  void PrecomputeReferenceWindows() {
    const int m = static_cast<int>(offsets_.size());
    weights_.assign(static_cast<size_t>(width_) * height_ * m, 0.f);
    rhat_.assign(static_cast<size_t>(width_) * height_ * m, 0.f);
    textured_.assign(static_cast<size_t>(width_) * height_, 0);
    const float inv_2sc2 = static_cast<float>(1.0 / (2.0 * options_.sigma_color * options_.sigma_color));
    const float inv_2ss2 = static_cast<float>(1.0 / (2.0 * options_.sigma_spatial * options_.sigma_spatial));
    const cv::Mat& g = ref_.gray;
    tbb::parallel_for(tbb::blocked_range<int>(0, height_), [&](const tbb::blocked_range<int>& r) {
      std::vector<float> vals(m);
      for (int y = r.begin(); y < r.end(); ++y)
        for (int x = 0; x < width_; ++x) {
          const size_t base = Index(x, y) * m;
          const float center = g.at<float>(y, x);
          float sw = 0.f;
          for (int k = 0; k < m; ++k) {
            const int xx = std::clamp(x + static_cast<int>(offsets_[k].first), 0, width_ - 1);
            const int yy = std::clamp(y + static_cast<int>(offsets_[k].second), 0, height_ - 1);
            vals[k] = g.at<float>(yy, xx);
            const float dc = vals[k] - center;
            const float ds2 = offsets_[k].first * offsets_[k].first + offsets_[k].second * offsets_[k].second;
            // Bilateral weights (Yoon & Kweon 2006): pixels unlike the centre
            // probably lie on another surface.
            const float w = std::exp(-dc * dc * inv_2sc2 - ds2 * inv_2ss2);
            weights_[base + k] = w;
            sw += w;
          }
          float mean = 0.f;
          for (int k = 0; k < m; ++k) {
            weights_[base + k] /= sw;
            mean += weights_[base + k] * vals[k];
          }
          float var = 0.f;
          for (int k = 0; k < m; ++k) var += weights_[base + k] * (vals[k] - mean) * (vals[k] - mean);
          if (var < 1e-5f) continue;  // below ~1 grey level of contrast NCC is noise
          // A window whose intensity is (nearly) an affine function of the pixel
          // position - a plain wall's shading ramp - matches every plane equally
          // well: NCC is invariant to gain and offset, and a homography maps a ramp
          // to a ramp. Only the variance left after the best (weighted) affine fit
          // localises the match, so such windows get no depth at all.
          if (min_texture_var_ > 0.f && AffineResidualVariance(&weights_[base], vals.data()) < min_texture_var_)
            continue;
          // The window may borrow its texture from another surface: a plain pillar's
          // rim, whose window reaches onto the textured wall behind it, would match
          // the wall and claim its depth through the pillar. Its own pixel's 3 x 3
          // neighbourhood is plain, so it gets no depth either.
          if (min_center_var_ > 0.f && CenterResidualVariance(g, x, y) < min_center_var_) continue;
          textured_[Index(x, y)] = 1;
          const float inv_std = 1.f / std::sqrt(var);
          for (int k = 0; k < m; ++k) rhat_[base + k] = (vals[k] - mean) * inv_std;
        }
    });
  }

  // Residual variance of the least-squares plane I = a + b dx + c dy over the 3 x 3
  // pixels around (x, y) (clamped at the border). The design is orthogonal, so
  // a = mean, b = sum(dx I) / 6, c = sum(dy I) / 6.
  float CenterResidualVariance(const cv::Mat& g, int x, int y) const {
    float sum = 0.f, sum2 = 0.f, sx = 0.f, sy = 0.f;
    for (int dy = -1; dy <= 1; ++dy)
      for (int dx = -1; dx <= 1; ++dx) {
        const float v = g.at<float>(std::clamp(y + dy, 0, height_ - 1), std::clamp(x + dx, 0, width_ - 1));
        sum += v;
        sum2 += v * v;
        sx += dx * v;
        sy += dy * v;
      }
    const float a = sum / 9.f, b = sx / 6.f, c = sy / 6.f;
    return std::max(0.f, (sum2 - 9.f * a * a - 6.f * b * b - 6.f * c * c) / 9.f);
  }

  // Weighted least-squares fit of I = a + b dx + c dy over the window samples;
  // returns the weighted variance of the residual (weights sum to 1).
  float AffineResidualVariance(const float* w, const float* vals) const {
    const int m = static_cast<int>(offsets_.size());
    Eigen::Matrix3f normal_matrix = Eigen::Matrix3f::Zero();
    Eigen::Vector3f rhs = Eigen::Vector3f::Zero();
    for (int k = 0; k < m; ++k) {
      const Eigen::Vector3f f(1.f, offsets_[k].first, offsets_[k].second);
      normal_matrix.noalias() += w[k] * f * f.transpose();
      rhs.noalias() += w[k] * vals[k] * f;
    }
    const Eigen::Vector3f coef = normal_matrix.ldlt().solve(rhs);
    float res = 0.f;
    for (int k = 0; k < m; ++k) {
      const float r = vals[k] - (coef[0] + coef[1] * offsets_[k].first + coef[2] * offsets_[k].second);
      res += w[k] * r * r;
    }
    return res;
  }

  // Aggregated matching cost of the plane (d, n) at pixel (x, y).
  float Cost(int x, int y, float d, const Eigen::Vector3f& n) const {
    if (!(d >= min_depth_ && d <= max_depth_)) return kInvalidCost;
    const size_t pix = Index(x, y);
    if (!textured_[pix]) return kInvalidCost;
    const Eigen::Vector3f ray = Ray(static_cast<float>(x), static_cast<float>(y));
    const Eigen::Vector3f point = ray * d;
    const float c = n.dot(point);
    if (c > -1e-6f) return kInvalidCost;  // plane seen edge-on or from behind
    const int m = static_cast<int>(offsets_.size());
    const float* w = &weights_[pix * m];
    const float* rh = &rhat_[pix * m];
    std::array<float, kMaxNeighbors> costs;
    const int ns = static_cast<int>(sources_.size());
    const Eigen::Vector3f m_vec = K_inv_.transpose() * n / c;
    const float r = static_cast<float>(options_.window_radius);
    for (int s = 0; s < ns; ++s) {
      const SourceView& sv = sources_[s];
      const Eigen::Matrix3f H = sv.A + sv.b * m_vec.transpose();
      const Eigen::Vector3f base = H * Eigen::Vector3f(static_cast<float>(x), static_cast<float>(y), 1.f);
      const Eigen::Vector3f hx = H.col(0), hy = H.col(1);
      // A view the window falls outside of gives no evidence either way: it costs
      // as much as an uncorrelated match (NCC 0), so a pixel seen well by two of
      // the best-num_best_views neighbours can still pass max_cost, while
      // hypotheses seen by more views are preferred.
      float cost = kOutsideViewCost;
      // The window maps to a convex quadrilateral when all corners are in front
      // of the source camera, so checking the corners bounds every sample.
      const float umax = static_cast<float>(sv.width - 1) - 1e-3f, vmax = static_cast<float>(sv.height - 1) - 1e-3f;
      bool inside = true;
      for (int corner = 0; corner < 4 && inside; ++corner) {
        const Eigen::Vector3f q = base + ((corner & 1) ? r : -r) * hx + ((corner & 2) ? r : -r) * hy;
        if (q.z() <= 1e-6f) {
          inside = false;
          break;
        }
        const float u = q.x() / q.z(), v = q.y() / q.z();
        inside = u >= 0.f && v >= 0.f && u < umax && v < vmax;
      }
      if (inside) {
        float sws = 0.f, swss = 0.f, swrs = 0.f;
        for (int k = 0; k < m; ++k) {
          const float qx = base.x() + offsets_[k].first * hx.x() + offsets_[k].second * hy.x();
          const float qy = base.y() + offsets_[k].first * hx.y() + offsets_[k].second * hy.y();
          const float qz = base.z() + offsets_[k].first * hx.z() + offsets_[k].second * hy.z();
          const float iz = 1.f / qz;
          const float u = std::clamp(qx * iz, 0.f, umax), v = std::clamp(qy * iz, 0.f, vmax);
          const int x0 = static_cast<int>(u), y0 = static_cast<int>(v);
          const float fx = u - x0, fy = v - y0;
          const float* p = sv.gray + y0 * sv.stride + x0;
          const float top = p[0] + fx * (p[1] - p[0]);
          const float bottom = p[sv.stride] + fx * (p[sv.stride + 1] - p[sv.stride]);
          const float val = top + fy * (bottom - top);
          const float wv = w[k] * val;
          sws += wv;
          swss += wv * val;
          swrs += rh[k] * wv;
        }
        const float var = swss - sws * sws;
        cost = var > 1e-7f ? std::clamp(1.f - swrs / std::sqrt(var), 0.f, 2.f) : kInvalidCost;
      }
      if (sv.prior && geom_weight_ > 0.f) cost += geom_weight_ * GeometricError(x, y, point, sv);
      costs[s] = cost;
    }
    if (ns == 0) return kInvalidCost;
    std::partial_sort(costs.begin(), costs.begin() + num_best_, costs.begin() + ns);
    float sum = 0.f;
    for (int k = 0; k < num_best_; ++k) sum += costs[k];
    return sum / num_best_;
  }

  // Forward-backward reprojection error through the source's previous depth map
  // (Schoenberger et al. 2016, eq. 7), capped.
  float GeometricError(int x, int y, const Eigen::Vector3f& point_in_ref, const SourceView& sv) const {
    const Eigen::Vector3f ps = sv.R * point_in_ref + sv.t;
    if (ps.z() <= 1e-6f) return geom_max_error_;
    const Eigen::Vector3f q = sv.K * ps;
    const int u = static_cast<int>(std::lround(q.x() / q.z())), v = static_cast<int>(std::lround(q.y() / q.z()));
    if (u < 0 || v < 0 || u >= sv.width || v >= sv.height) return geom_max_error_;
    const float ds = sv.prior->depth.at<float>(v, u);
    if (!(ds > 0.f)) return geom_max_error_;
    const Eigen::Vector3f back_in_src = sv.K_inv * Eigen::Vector3f(static_cast<float>(u), static_cast<float>(v), 1.f) * ds;
    const Eigen::Vector3f back_in_ref = sv.R.transpose() * (back_in_src - sv.t);
    if (back_in_ref.z() <= 1e-6f) return geom_max_error_;
    const Eigen::Vector3f pr = K_ * back_in_ref;
    const float ex = pr.x() / pr.z() - x, ey = pr.y() / pr.z() - y;
    return std::min(geom_max_error_, std::sqrt(ex * ex + ey * ey));
  }

  // Tries a hypothesis; keeps it when it lowers the cost.
  void TryHypothesis(int x, int y, float d, const Eigen::Vector3f& n) {
    const size_t i = Index(x, y);
    const float c = Cost(x, y, d, n);
    if (c < cost_[i]) {
      cost_[i] = c;
      depth_[i] = d;
      normal_[i] = n;
    }
  }

  // Depth at (x, y) of the plane hypothesised at pixel q.
  bool PlaneDepthAt(size_t q, int qx, int qy, int x, int y, const Eigen::Vector3f& ray, float* d) const {
    const Eigen::Vector3f& n = normal_[q];
    const float c = n.dot(Ray(static_cast<float>(qx), static_cast<float>(qy)) * depth_[q]);
    const float denom = n.dot(ray);
    if (std::abs(denom) < 1e-6f) return false;
    *d = c / denom;
    return *d >= min_depth_ && *d <= max_depth_;
  }

  void Propagate(int x, int y) {
    // Red-black pattern (Galliani et al. 2015): in each of the four directions the
    // cheapest of the pixels at odd distances 1..11 (all of the other colour, so
    // they are not being written in this half-sweep). Picking one per direction by
    // its stored cost, rather than evaluating near and far ones, halves the cost
    // evaluations for the same propagation reach.
    const Eigen::Vector3f ray = Ray(static_cast<float>(x), static_cast<float>(y));
    static constexpr int kDirs[4][2] = {{1, 0}, {-1, 0}, {0, 1}, {0, -1}};
    std::array<std::pair<int, int>, 4> candidates;
    int count = 0;
    for (const auto& dir : kDirs) {
      int best_x = -1, best_y = -1;
      float best_cost = kInvalidCost;
      for (int dist = 1; dist <= 11; dist += 2) {
        const int fx = x + dir[0] * dist, fy = y + dir[1] * dist;
        if (fx < 0 || fy < 0 || fx >= width_ || fy >= height_) break;
        const float c = cost_[Index(fx, fy)];
        if (c < best_cost) {
          best_cost = c;
          best_x = fx;
          best_y = fy;
        }
      }
      if (best_x >= 0) candidates[count++] = {best_x, best_y};
    }
    // Converged regions share one plane: a candidate equal to the current
    // hypothesis or to one tried already costs the same, so skip it (this removes
    // most evaluations after the first iteration).
    std::array<std::pair<const Eigen::Vector3f*, float>, 4> tried;
    int num_tried = 0;
    const size_t self = Index(x, y);
    for (int k = 0; k < count; ++k) {
      const auto [qx, qy] = candidates[k];
      const size_t q = Index(qx, qy);
      if (cost_[q] >= kInvalidCost) continue;
      const Eigen::Vector3f& n = normal_[q];
      float d;
      if (!PlaneDepthAt(q, qx, qy, x, y, ray, &d)) continue;
      if (n == normal_[self] && std::abs(d - depth_[self]) <= 1e-5f * d) continue;
      bool seen = false;
      for (int t = 0; t < num_tried && !seen; ++t)
        seen = *tried[t].first == n && std::abs(tried[t].second - d) <= 1e-5f * d;
      if (seen) continue;
      tried[num_tried++] = {&n, d};
      TryHypothesis(x, y, d, n);
    }
  }

  Eigen::Vector3f PerturbNormal(const Eigen::Vector3f& n, float amount, const Eigen::Vector3f& view,
                                PixelRng* rng) const {
    Eigen::Vector3f p = n + amount * Eigen::Vector3f(rng->Symmetric(), rng->Symmetric(), rng->Symmetric());
    p.normalize();
    if (p.dot(view) < 0.17f) return n;
    return p;
  }

  void Refine(int x, int y, float depth_perturbation, float normal_perturbation, PixelRng* rng) {
    const size_t i = Index(x, y);
    const Eigen::Vector3f view = -Ray(static_cast<float>(x), static_cast<float>(y)).normalized();
    const float d = depth_[i];
    const Eigen::Vector3f n = normal_[i];
    // Perturbed depth with the current normal, the current depth with a perturbed
    // normal, and a fresh random hypothesis (escapes wrong basins early on).
    TryHypothesis(x, y, d * (1.f + depth_perturbation * rng->Symmetric()), n);
    TryHypothesis(x, y, depth_[i], PerturbNormal(normal_[i], normal_perturbation, view, rng));
    TryHypothesis(x, y, RandomDepth(rng), RandomNormal(x, y, rng));
  }

  const WorkingView& ref_;
  const MvsOptions& options_;
  uint64_t seed_;
  int width_ = 0, height_ = 0;
  Eigen::Matrix3f K_, K_inv_;
  float min_depth_ = 0, max_depth_ = 0;
  std::vector<SourceView> sources_;
  int num_best_ = 1;
  float min_texture_var_ = 0.f;
  float min_center_var_ = 0.f;
  float geom_weight_ = 0.f, geom_max_error_ = 3.f;
  std::vector<std::pair<float, float>> offsets_;
  std::vector<float> weights_, rhat_;
  std::vector<uint8_t> textured_;
  std::vector<float> depth_;
  std::vector<Eigen::Vector3f> normal_;
  std::vector<float> cost_;
};

}  // namespace

DepthNormalMap RunPatchMatch(const WorkingView& ref, const std::vector<const WorkingView*>& neighbors,
                             const MvsOptions& options, uint64_t seed, int num_iterations,
                             const DepthNormalMap* init, const GeometricPrior* geometric) {
  Sweep sweep(ref, neighbors, options, seed, geometric);
  sweep.Initialize(init);
  // A geometric pass starts from converged maps: skip the coarse perturbations.
  const int first = init ? 2 : 0;
  for (int it = 0; it < num_iterations; ++it) sweep.Iterate(first + it, first + num_iterations);
  return sweep.Result();
}

}  // namespace dnd::mvs_internal
