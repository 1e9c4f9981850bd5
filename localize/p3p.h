#pragma once
// Minimal absolute-pose solver from three 2D-3D correspondences.
//
// Lambda Twist: M. Persson and K. Nordberg, "Lambda Twist: An Accurate Fast Robust
// Perspective Three Point (P3P) Solver", ECCV 2018. The three depths (lambdas)
// satisfy three quadrics; one real root of a cubic makes their pencil degenerate,
// which factors it into two lines, each giving at most two candidate depth
// triples; a few Gauss-Newton steps polish the depths before the rotation is
// recovered in closed form. Up to four solutions.
//
// A pure function: no options, no logging, no allocation beyond the output.
#include <array>
#include <vector>

#include <Eigen/Core>

#include "core/rigid3.h"

namespace dnd {

// Finds every cam_from_world with lambda_i * bearing_i = R * point_in_world_i + t,
// lambda_i > 0. `bearings` are unit-norm rays in camera coordinates (already
// undistorted through the camera model, e.g. Camera::CamFromImg normalised).
// Writes the candidates into *cam_from_world (cleared first) and returns how many
// (0 for degenerate configurations: collinear points, coincident rays).
int SolveP3P(const std::array<Eigen::Vector3d, 3>& bearings,
             const std::array<Eigen::Vector3d, 3>& points_in_world,
             std::vector<Rigid3d>* cam_from_world);

}  // namespace dnd
