#pragma once
// Camera models exactly as COLMAP defines them (src/colmap/sensor/models.h), with
// parameters in COLMAP's order. Pixel coordinates follow OpenCV: the centre of the
// top-left pixel is (0,0). COLMAP's pixel centres are offset by +0.5; the COLMAP
// reader/writer (datasets/colmap_model.h) converts cx, cy at the boundary, so a
// Camera inside dnd always uses the OpenCV convention.
#include <Eigen/Core>
#include <string>
#include <vector>

namespace dnd {

enum class CameraModel {
  kSimplePinhole,  // f, cx, cy
  kPinhole,        // fx, fy, cx, cy
  kSimpleRadial,   // f, cx, cy, k
  kRadial,         // f, cx, cy, k1, k2
  kOpenCV,         // fx, fy, cx, cy, k1, k2, p1, p2
  kFullOpenCV,     // fx, fy, cx, cy, k1, k2, p1, p2, k3, k4, k5, k6
};

// "PINHOLE" <-> kPinhole etc., COLMAP's spelling. FromString throws InputError on
// an unknown name.
std::string CameraModelToString(CameraModel model);
CameraModel CameraModelFromString(const std::string& name);
// Number of parameters a model takes (3 for SIMPLE_PINHOLE ... 12 for FULL_OPENCV).
int CameraModelNumParams(CameraModel model);

struct Camera {
  CameraModel model = CameraModel::kPinhole;
  int width = 0;   // pixels
  int height = 0;  // pixels
  std::vector<double> params;  // COLMAP order, OpenCV pixel convention

  static Camera Pinhole(int width, int height, double fx, double fy, double cx, double cy);
  // Builds from a model name and parameters; throws InputError when the count is wrong.
  static Camera FromModel(const std::string& model_name, int width, int height,
                          const std::vector<double>& params);

  double FocalX() const;
  double FocalY() const;
  double PrincipalX() const;
  double PrincipalY() const;
  bool HasDistortion() const;  // any non-zero distortion coefficient

  // Projects a point in camera coordinates (z > 0 expected) to pixels.
  Eigen::Vector2d ImgFromCam(const Eigen::Vector3d& point_in_cam) const;
  // Same, with the 2x3 Jacobian d(pixel)/d(point_in_cam) when `jacobian` is non-null.
  Eigen::Vector2d ImgFromCam(const Eigen::Vector3d& point_in_cam,
                             Eigen::Matrix<double, 2, 3>* jacobian) const;
  // Unprojects a pixel to normalised camera coordinates (x, y, 1), removing
  // distortion iteratively (Newton on the distortion function, as COLMAP does).
  Eigen::Vector3d CamFromImg(const Eigen::Vector2d& pixel) const;

  // Distortion on normalised coordinates (undistorted -> distorted), no intrinsics.
  Eigen::Vector2d Distort(const Eigen::Vector2d& undistorted) const;
  // Inverse of Distort by Newton iterations; exact to ~1e-10 in normalised units.
  Eigen::Vector2d Undistort(const Eigen::Vector2d& distorted) const;

  // 3x3 K of the linear part (distortion ignored).
  Eigen::Matrix3d CalibrationMatrix() const;
  // Returns a copy scaled to a new resolution (intrinsics scaled, distortion kept).
  Camera Scaled(int new_width, int new_height) const;
  // Throws InputError naming `what` when params are inconsistent with the model or size <= 0.
  void Validate(const std::string& what) const;
  // "PINHOLE 640 480 fx fy cx cy" (COLMAP model line, our pixel convention).
  std::string ToString() const;
};

// Parses a COLMAP-style model line "MODEL W H p1 p2 ..." (as in a TUM camera.txt).
// Throws InputError(file, line) on a malformed line.
Camera ParseCameraLine(const std::string& line, const std::string& file, int line_number);

}  // namespace dnd
