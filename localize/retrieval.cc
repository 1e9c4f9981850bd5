#include "localize/retrieval.h"

#include <algorithm>
#include <cmath>
#include <cstring>
#include <limits>
#include <numeric>
#include <random>

#include <Eigen/Dense>
#include <tbb/parallel_for.h>

#include "core/byte_stream.h"
#include "core/error.h"
#include "localize/internal/descriptor_dots.h"

namespace dnd {

bool RetrievalOptions::Check(std::string* why) const {
  auto fail = [&](const std::string& m) { if (why) *why = m; return false; };
  if (vocabulary_size < 1 || vocabulary_size > 4096) return fail("vocabulary_size must be in [1, 4096]");
  if (max_training_descriptors < vocabulary_size)
    return fail("max_training_descriptors must be >= vocabulary_size");
  if (kmeans_iterations < 1) return fail("kmeans_iterations must be >= 1");
  if (pca_dims < 0) return fail("pca_dims must be >= 0 (0 = no PCA)");
  if (pca_min_images < 0) return fail("pca_min_images must be >= 0");
  if (max_pca_images < 2) return fail("max_pca_images must be >= 2");
  if (!(whitening_regularization >= 0)) return fail("whitening_regularization must be >= 0");
  return true;
}

namespace {

using RowMatrixXf = Eigen::Matrix<float, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor>;
constexpr int kDescriptorDims = 128;
constexpr char kMagic[8] = {'D', 'N', 'D', 'V', 'L', 'A', 'D', '1'};
constexpr uint32_t kBlobVersion = 1;

// uint8 RootSIFT rows -> float rows of unit L2 norm (zero rows stay zero).
RowMatrixXf ToUnitFloat(const cv::Mat& descriptors) {
  if (descriptors.empty()) return RowMatrixXf(0, kDescriptorDims);
  if (descriptors.cols != kDescriptorDims || (descriptors.type() != CV_8U && descriptors.type() != CV_32F)) {
    throw InputError("retrieval: descriptors must be N x 128 CV_8U or CV_32F, got " +
                     std::to_string(descriptors.rows) + " x " + std::to_string(descriptors.cols));
  }
  RowMatrixXf out(descriptors.rows, kDescriptorDims);
  for (int r = 0; r < descriptors.rows; ++r) {
    if (descriptors.type() == CV_8U) {
      const uint8_t* row = descriptors.ptr<uint8_t>(r);
      for (int c = 0; c < kDescriptorDims; ++c) out(r, c) = row[c];
    } else {
      const float* row = descriptors.ptr<float>(r);
      for (int c = 0; c < kDescriptorDims; ++c) out(r, c) = row[c];
    }
    const float n = out.row(r).norm();
    if (n > 0) out.row(r) /= n;
  }
  return out;
}

// x.c - |c|^2/2 for every row of x (unit descriptors) and centre c: the larger, the
// nearer. One product through DescriptorDots (AVX2 where the CPU has it).
RowMatrixXf CentreScores(const float* x, int rows, const RowMatrixXf& centres, const Eigen::VectorXf& half_sq_norms) {
  RowMatrixXf scores(rows, centres.rows());
  DescriptorDots(x, rows, centres.data(), static_cast<int>(centres.rows()), scores.data());
  scores.rowwise() -= half_sq_norms.transpose();
  return scores;
}

// Index of the nearest centre per row: argmax_c (x.c - |c|^2/2), a GEMM.
std::vector<int> Assign(const RowMatrixXf& x, const RowMatrixXf& centres,
                        const Eigen::VectorXf& half_sq_norms) {
  std::vector<int> labels(x.rows());
  const int chunk = 4096;
  const int num_chunks = (static_cast<int>(x.rows()) + chunk - 1) / chunk;
  tbb::parallel_for(0, num_chunks, [&](int ci) {
    const int begin = ci * chunk;
    const int end = std::min<int>(x.rows(), begin + chunk);
    const RowMatrixXf scores = CentreScores(x.row(begin).data(), end - begin, centres, half_sq_norms);
    for (int r = begin; r < end; ++r) {
      Eigen::Index best;
      scores.row(r - begin).maxCoeff(&best);
      labels[r] = static_cast<int>(best);
    }
  });
  return labels;
}

// Seeded k-means (k-means++ initialisation, Arthur & Vassilvitskii 2007; Lloyd).
RowMatrixXf KMeans(const RowMatrixXf& x, int k, int iterations, uint64_t seed) {
  const int n = static_cast<int>(x.rows());
  std::mt19937_64 rng(seed);
  auto uniform01 = [&rng] { return (rng() >> 11) * (1.0 / 9007199254740992.0); };
  RowMatrixXf centres(k, kDescriptorDims);
  std::vector<double> d2(n, std::numeric_limits<double>::infinity());
  int first = static_cast<int>(rng() % n);
  centres.row(0) = x.row(first);
  for (int c = 1; c < k; ++c) {
    double total = 0.0;
    for (int i = 0; i < n; ++i) {
      d2[i] = std::min<double>(d2[i], (x.row(i) - centres.row(c - 1)).squaredNorm());
      total += d2[i];
    }
    int pick = n - 1;
    if (total > 0) {
      double target = uniform01() * total;
      for (int i = 0; i < n; ++i) {
        target -= d2[i];
        if (target <= 0) { pick = i; break; }
      }
    } else {
      pick = static_cast<int>(rng() % n);
    }
    centres.row(c) = x.row(pick);
  }
  for (int iter = 0; iter < iterations; ++iter) {
    const Eigen::VectorXf half = 0.5f * centres.rowwise().squaredNorm();
    const std::vector<int> labels = Assign(x, centres, half);
    RowMatrixXf sums = RowMatrixXf::Zero(k, kDescriptorDims);
    std::vector<int> counts(k, 0);
    for (int i = 0; i < n; ++i) {
      sums.row(labels[i]) += x.row(i);
      ++counts[labels[i]];
    }
    for (int c = 0; c < k; ++c) {
      if (counts[c] > 0) {
        centres.row(c) = sums.row(c) / static_cast<float>(counts[c]);
      } else {
        centres.row(c) = x.row(static_cast<int>(rng() % n));  // re-seed an empty cluster
      }
    }
  }
  return centres;
}

class VladIndex : public RetrievalIndex {
 public:
  explicit VladIndex(const RetrievalOptions& options) : options_(options) {}

  void Build(const std::vector<cv::Mat>& database_descriptors) override {
    if (database_descriptors.empty()) throw InputError("retrieval: no database images to index");
    // Training sample for the vocabulary, drawn with the seed.
    std::vector<RowMatrixXf> per_image;
    per_image.reserve(database_descriptors.size());
    size_t total = 0;
    for (const cv::Mat& d : database_descriptors) {
      per_image.push_back(ToUnitFloat(d));
      total += per_image.back().rows();
    }
    if (total < static_cast<size_t>(options_.vocabulary_size)) {
      throw InputError("retrieval: only " + std::to_string(total) + " descriptors in the database, " +
                       "fewer than the vocabulary size " + std::to_string(options_.vocabulary_size));
    }
    std::vector<std::pair<int, int>> ids;  // (image, row)
    ids.reserve(total);
    for (int i = 0; i < static_cast<int>(per_image.size()); ++i) {
      for (int r = 0; r < per_image[i].rows(); ++r) ids.emplace_back(i, r);
    }
    std::mt19937_64 rng(options_.seed);
    if (ids.size() > static_cast<size_t>(options_.max_training_descriptors)) {
      // Partial Fisher-Yates with our own reduction (portable across standard libraries).
      for (size_t i = 0; i < static_cast<size_t>(options_.max_training_descriptors); ++i) {
        const size_t j = i + rng() % (ids.size() - i);
        std::swap(ids[i], ids[j]);
      }
      ids.resize(options_.max_training_descriptors);
    }
    RowMatrixXf training(ids.size(), kDescriptorDims);
    for (size_t i = 0; i < ids.size(); ++i) training.row(i) = per_image[ids[i].first].row(ids[i].second);
    centres_ = KMeans(training, options_.vocabulary_size, options_.kmeans_iterations, rng());
    half_sq_norms_ = 0.5f * centres_.rowwise().squaredNorm();

    // Raw VLAD of every database image, then PCA (+ whitening) learned on them.
    const int n = static_cast<int>(per_image.size());
    const int raw_dims = options_.vocabulary_size * kDescriptorDims;
    RowMatrixXf raw(n, raw_dims);
    tbb::parallel_for(0, n, [&](int i) { raw.row(i) = RawVlad(per_image[i]).transpose(); });
    LearnProjection(raw);
    database_ = RowMatrixXf(n, Dimensions());
    if (projection_.rows() == 0) {
      tbb::parallel_for(0, n, [&](int i) { database_.row(i) = Project(raw.row(i).transpose()).transpose(); });
      return;
    }
    // Blocks of rows through one product each: a matrix-vector product per image read
    // the whole projection (d x raw dims) once per image.
    const int block = 256;
    const int blocks = (n + block - 1) / block;
    tbb::parallel_for(0, blocks, [&](int b) {
      const int begin = b * block, rows = std::min(n, begin + block) - begin;
      RowMatrixXf y = (raw.middleRows(begin, rows).rowwise() - mean_.transpose()) * projection_.transpose();
      for (int r = 0; r < rows; ++r) {
        const float norm = y.row(r).norm();
        if (raw.row(begin + r).isZero()) {
          y.row(r).setZero();
        } else if (norm > 0) {
          y.row(r) /= norm;
        }
      }
      database_.middleRows(begin, rows) = y;
    });
  }

  std::vector<float> Describe(const cv::Mat& descriptors) const override {
    const Eigen::VectorXf v = Project(RawVlad(ToUnitFloat(descriptors)));
    return std::vector<float>(v.data(), v.data() + v.size());
  }

  std::vector<int> NearestWords(const cv::Mat& descriptors, int k) const override {
    const RowMatrixXf x = ToUnitFloat(descriptors);
    const int words = static_cast<int>(centres_.rows());
    const int keep = std::max(1, std::min(k, words));
    std::vector<int> out(static_cast<size_t>(x.rows()) * keep);
    if (x.rows() == 0) return out;
    const RowMatrixXf scores = CentreScores(x.data(), static_cast<int>(x.rows()), centres_, half_sq_norms_);
    std::vector<int> order(words);
    for (int r = 0; r < x.rows(); ++r) {
      std::iota(order.begin(), order.end(), 0);
      // Ties broken by index, so the words are deterministic.
      std::partial_sort(order.begin(), order.begin() + keep, order.end(), [&](int a, int b) {
        return scores(r, a) > scores(r, b) || (scores(r, a) == scores(r, b) && a < b);
      });
      std::copy(order.begin(), order.begin() + keep, out.begin() + static_cast<size_t>(r) * keep);
    }
    return out;
  }

  int VocabularySize() const override { return static_cast<int>(centres_.rows()); }

  std::vector<RetrievalMatch> Query(const cv::Mat& descriptors, int k) const override {
    const Eigen::VectorXf v = Project(RawVlad(ToUnitFloat(descriptors)));
    const Eigen::VectorXf scores = database_ * v;
    std::vector<int> order(scores.size());
    std::iota(order.begin(), order.end(), 0);
    const int keep = std::max(0, std::min<int>(k, static_cast<int>(order.size())));
    // Ties broken by index, so results are deterministic.
    std::partial_sort(order.begin(), order.begin() + keep, order.end(), [&](int a, int b) {
      return scores[a] > scores[b] || (scores[a] == scores[b] && a < b);
    });
    std::vector<RetrievalMatch> out(keep);
    for (int i = 0; i < keep; ++i) out[i] = {order[i], static_cast<double>(scores[order[i]])};
    return out;
  }

  int NumImages() const override { return static_cast<int>(database_.rows()); }
  int Dimensions() const override {
    return projection_.rows() > 0 ? static_cast<int>(projection_.rows())
                                  : static_cast<int>(centres_.rows()) * kDescriptorDims;
  }

  std::vector<uint8_t> Serialize() const override {
    ByteWriter w;
    for (char c : kMagic) w.Put(c);
    w.Put(kBlobVersion);
    w.Put(static_cast<uint32_t>(centres_.rows()));
    w.Put(static_cast<uint32_t>(projection_.rows()));
    w.Put(static_cast<uint32_t>(database_.rows()));
    w.PutBytes(centres_.data(), centres_.size() * sizeof(float));
    w.PutBytes(mean_.data(), mean_.size() * sizeof(float));
    w.PutBytes(projection_.data(), projection_.size() * sizeof(float));
    w.PutBytes(database_.data(), database_.size() * sizeof(float));
    return std::vector<uint8_t>(w.bytes().begin(), w.bytes().end());
  }

  void Deserialize(const std::vector<uint8_t>& blob, const std::string& what) {
    if (blob.empty()) throw InputError(what, 0, "retrieval index is empty");
    ByteReader r(blob.data(), blob.size(), what, "retrieval index is ");
    for (char c : kMagic) {
      if (r.Get<char>() != c) throw InputError(what, 0, "not a dnd VLAD retrieval index");
    }
    const uint32_t version = r.Get<uint32_t>();
    if (version != kBlobVersion) {
      throw InputError(what, 0, "retrieval index version " + std::to_string(version) +
                                    ", this build reads version " + std::to_string(kBlobVersion));
    }
    const uint32_t k = r.Get<uint32_t>();
    const uint32_t d = r.Get<uint32_t>();
    const uint32_t n = r.Get<uint32_t>();
    if (k < 1 || k > 4096 || d > k * kDescriptorDims || n > (1u << 26)) {
      throw InputError(what, 0, "retrieval index header is inconsistent");
    }
    const int raw_dims = static_cast<int>(k) * kDescriptorDims;
    // The header's sizes must add up to the bytes that follow before anything is
    // allocated: a damaged header asked for terabytes (std::bad_alloc naming nothing).
    const uint64_t cols = d > 0 ? d : static_cast<uint64_t>(raw_dims);
    const uint64_t floats = uint64_t{k} * kDescriptorDims + (d > 0 ? uint64_t(raw_dims) : 0) +
                            uint64_t{d} * (d > 0 ? uint64_t(raw_dims) : 0) + uint64_t{n} * cols;
    if (floats * sizeof(float) != r.remaining()) {
      throw InputError(what, 0,
                       "retrieval index header (k " + std::to_string(k) + ", d " + std::to_string(d) + ", n " +
                           std::to_string(n) + ") needs " + std::to_string(floats * sizeof(float)) +
                           " bytes, the file has " + std::to_string(r.remaining()));
    }
    centres_.resize(k, kDescriptorDims);
    r.GetBytes(centres_.data(), centres_.size() * sizeof(float));
    mean_.resize(d > 0 ? raw_dims : 0);
    r.GetBytes(mean_.data(), mean_.size() * sizeof(float));
    projection_.resize(d, d > 0 ? raw_dims : 0);
    r.GetBytes(projection_.data(), projection_.size() * sizeof(float));
    database_.resize(n, d > 0 ? static_cast<int>(d) : raw_dims);
    r.GetBytes(database_.data(), database_.size() * sizeof(float));
    if (!r.AtEnd()) throw InputError(what, 0, "retrieval index has trailing bytes");
    half_sq_norms_ = 0.5f * centres_.rowwise().squaredNorm();
    options_.vocabulary_size = static_cast<int>(k);
  }

 private:
  // Hard-assignment VLAD with signed square root and intra-normalisation
  // (Arandjelovic & Zisserman 2013), then global L2 normalisation.
  Eigen::VectorXf RawVlad(const RowMatrixXf& x) const {
    const int k = static_cast<int>(centres_.rows());
    Eigen::VectorXf v = Eigen::VectorXf::Zero(k * kDescriptorDims);
    if (x.rows() == 0) return v;
    const RowMatrixXf scores = CentreScores(x.data(), static_cast<int>(x.rows()), centres_, half_sq_norms_);
    for (int r = 0; r < x.rows(); ++r) {
      Eigen::Index c;
      scores.row(r).maxCoeff(&c);
      v.segment<kDescriptorDims>(c * kDescriptorDims) += (x.row(r) - centres_.row(c)).transpose();
    }
    v = v.unaryExpr([](float a) { return std::copysign(std::sqrt(std::abs(a)), a); });
    for (int c = 0; c < k; ++c) {
      auto block = v.segment<kDescriptorDims>(c * kDescriptorDims);
      const float norm = block.norm();
      if (norm > 0) block /= norm;
    }
    const float norm = v.norm();
    if (norm > 0) v /= norm;
    return v;
  }

  Eigen::VectorXf Project(const Eigen::VectorXf& raw) const {
    if (raw.isZero()) return Eigen::VectorXf::Zero(Dimensions());
    Eigen::VectorXf y = projection_.rows() > 0 ? Eigen::VectorXf(projection_ * (raw - mean_)) : raw;
    const float norm = y.norm();
    if (norm > 0) y /= norm;
    return y;
  }

  // PCA through the M x M Gram matrix of M <= max_pca_images database images
  // (M << raw dimensions), evenly spread over the database.
  void LearnProjection(const RowMatrixXf& raw) {
    const int n = static_cast<int>(raw.rows());
    const int m = std::min(n, options_.max_pca_images);
    const int dims = std::min<int>({options_.pca_dims, m - 1, static_cast<int>(raw.cols())});
    if (options_.pca_dims == 0 || dims < 1 || n < options_.pca_min_images) {
      mean_.resize(0);
      projection_.resize(0, 0);
      return;
    }
    // A copy only when sampling: the raw rows of a whole database are N x 32768 floats.
    RowMatrixXf sample;
    if (m < n) {
      sample.resize(m, raw.cols());
      for (int s = 0; s < m; ++s) sample.row(s) = raw.row(static_cast<int>(static_cast<int64_t>(s) * (n - 1) / (m - 1)));
    }
    const RowMatrixXf& rows = m < n ? sample : raw;
    mean_ = rows.colwise().mean().transpose();
    const Eigen::MatrixXd centred = (rows.rowwise() - mean_.transpose()).cast<double>();
    const Eigen::MatrixXd gram = centred * centred.transpose();
    Eigen::SelfAdjointEigenSolver<Eigen::MatrixXd> eig(gram);
    const Eigen::VectorXd values = eig.eigenvalues();  // ascending
    const double largest = std::max(values[m - 1], 1e-30);
    std::vector<int> kept;
    for (int i = m - 1; i >= 0 && static_cast<int>(kept.size()) < dims; --i) {
      if (values[i] <= 1e-9 * largest) break;
      kept.push_back(i);
    }
    if (kept.empty()) {
      mean_.resize(0);
      projection_.resize(0, 0);
      return;
    }
    // Principal directions in raw space, centred^T v / sqrt(lambda) (unit norm), in
    // one product; each then scaled by its whitening factor.
    Eigen::MatrixXd vectors(m, static_cast<int>(kept.size()));
    Eigen::VectorXd scale(static_cast<int>(kept.size()));
    for (size_t c = 0; c < kept.size(); ++c) {
      const double lambda = values[kept[c]];
      vectors.col(c) = eig.eigenvectors().col(kept[c]);
      double whitening = 1.0;
      if (options_.whiten) {
        const double variance = lambda / m;
        const double reg = options_.whitening_regularization * largest / m;
        whitening = 1.0 / std::sqrt(variance + reg);
      }
      scale[c] = whitening / std::sqrt(lambda);
    }
    const Eigen::MatrixXd directions = centred.transpose() * vectors;  // raw dims x kept
    projection_ = (directions * scale.asDiagonal()).transpose().cast<float>();
  }

  RetrievalOptions options_;
  RowMatrixXf centres_;          // K x 128
  Eigen::VectorXf half_sq_norms_;
  Eigen::VectorXf mean_;         // raw dims (empty without PCA)
  RowMatrixXf projection_;       // d x raw dims (empty without PCA)
  RowMatrixXf database_;         // N x Dimensions(), unit rows
};

}  // namespace

std::unique_ptr<RetrievalIndex> RetrievalIndex::Create(const RetrievalOptions& options) {
  std::string why;
  if (!options.Check(&why)) throw InputError("retrieval options: " + why);
  return std::make_unique<VladIndex>(options);
}

std::unique_ptr<RetrievalIndex> RetrievalIndex::Deserialize(const std::vector<uint8_t>& blob,
                                                            const std::string& what) {
  auto index = std::make_unique<VladIndex>(RetrievalOptions{});
  index->Deserialize(blob, what);
  return index;
}

void BuildRetrievalIndex(MapBundle* map, const RetrievalOptions& options) {
  if (map->images.empty()) throw InputError("map bundle has no database images to index for retrieval");
  std::vector<cv::Mat> descriptors;
  descriptors.reserve(map->images.size());
  for (const MapImage& image : map->images) descriptors.push_back(image.descriptors);
  auto index = RetrievalIndex::Create(options);
  index->Build(descriptors);
  map->retrieval_blob = index->Serialize();
  map->info["retrieval"] = {{"method", "vlad"},
                            {"vocabulary_size", options.vocabulary_size},
                            {"dimensions", index->Dimensions()},
                            {"pca", index->Dimensions() < options.vocabulary_size * 128},
                            {"whiten", options.whiten},
                            {"whitening_regularization", options.whitening_regularization},
                            {"seed", options.seed},
                            {"images", index->NumImages()}};
}

std::unique_ptr<RetrievalIndex> LoadRetrievalIndex(const MapBundle& map) {
  if (map.retrieval_blob.empty()) {
    throw InputError("retrieval.bin", 0, "map bundle has no retrieval index; rebuild it with dnd map");
  }
  auto index = RetrievalIndex::Deserialize(map.retrieval_blob, "retrieval.bin");
  if (index->NumImages() != static_cast<int>(map.images.size())) {
    throw InputError("retrieval.bin", 0,
                     "retrieval index covers " + std::to_string(index->NumImages()) +
                         " images but the map has " + std::to_string(map.images.size()) +
                         "; rebuild it with dnd map");
  }
  return index;
}

}  // namespace dnd
