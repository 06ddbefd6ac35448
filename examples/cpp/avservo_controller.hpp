// A ros2_control-shaped controller around the avservo C API: on_configure reads the config,
// on_activate resets, update() reads the joint state and the newest image point and writes the
// joint efforts. Real-time safe in update(): no allocation, no lock, no exception (the image point
// comes through a single-producer slot written by the camera thread).
#pragma once

#include <avservo.h>

#include <atomic>
#include <cmath>
#include <cstdio>
#include <string>

#include "ros2_control_standin.hpp"  // with ROS: controller_interface/controller_interface.hpp

namespace avservo_ros {

// The newest detected image point [px] and its exposure time [s], written by the camera
// callback (another thread), read by update(): a seqlock, wait-free for the reader.
class ImagePointSlot {
 public:
  void write(double u, double v, double t_exposure) {
    seq_.fetch_add(1, std::memory_order_acq_rel);  // odd: writing
    u_.store(u, std::memory_order_relaxed);
    v_.store(v, std::memory_order_relaxed);
    t_.store(t_exposure, std::memory_order_relaxed);
    seq_.fetch_add(1, std::memory_order_release);  // even: done, a new frame
  }
  // a frame newer than the last one read: true and its values; else false
  bool read_new(double y[2], double *t_exposure) {
    for (int tries = 0; tries < 4; tries++) {
      uint64_t s0 = seq_.load(std::memory_order_acquire);
      if (s0 & 1u) continue;
      if (s0 == seen_) return false;
      y[0] = u_.load(std::memory_order_relaxed);
      y[1] = v_.load(std::memory_order_relaxed);
      *t_exposure = t_.load(std::memory_order_relaxed);
      std::atomic_thread_fence(std::memory_order_acquire);
      if (seq_.load(std::memory_order_relaxed) == s0) {
        seen_ = s0;
        return true;
      }
    }
    return false;  // being written: taken at the next tick
  }

 private:
  std::atomic<uint64_t> seq_{0};
  std::atomic<double> u_{0.0}, v_{0.0}, t_{NAN};
  uint64_t seen_ = 0;
};

class VisualServoController : public controller_interface::ControllerInterface {
 public:
  ~VisualServoController() override { avservo_destroy(ctrl_); }

  controller_interface::InterfaceConfiguration command_interface_configuration() const override {
    return {controller_interface::interface_configuration_type::INDIVIDUAL, {"joint1/effort", "joint2/effort"}};
  }
  controller_interface::InterfaceConfiguration state_interface_configuration() const override {
    return {controller_interface::interface_configuration_type::INDIVIDUAL,
            {"joint1/position", "joint2/position", "joint1/velocity", "joint2/velocity"}};
  }

  controller_interface::CallbackReturn on_init() override { return controller_interface::CallbackReturn::OK; }

  // not real-time: parses and validates the config (the same file validated in avservo)
  controller_interface::CallbackReturn on_configure(const rclcpp_lifecycle::State &) override {
    char err[AVSERVO_MESSAGE_CAPACITY];
    avservo_destroy(ctrl_);
    ctrl_ = nullptr;
    if (avservo_abi_version() != AVSERVO_ABI_VERSION ||
        avservo_create_from_file(param_config_file.c_str(), &ctrl_, err, sizeof err) != AVSERVO_OK) {
      std::fprintf(stderr, "avservo: on_configure: %s\n", ctrl_ ? "" : err);
      return controller_interface::CallbackReturn::ERROR;
    }
    return controller_interface::CallbackReturn::OK;
  }

  // the controller starts afresh: its clock restarts at the first update
  controller_interface::CallbackReturn on_activate(const rclcpp_lifecycle::State &) override {
    if (avservo_reset(ctrl_) != AVSERVO_OK) return controller_interface::CallbackReturn::ERROR;
    t0_ns_ = -1;
    return controller_interface::CallbackReturn::OK;
  }

  controller_interface::CallbackReturn on_deactivate(const rclcpp_lifecycle::State &) override {
    for (auto &c : command_interfaces_) c.set_value(0.0);
    return controller_interface::CallbackReturn::OK;
  }

  // real-time: one avservo_step per controller-manager cycle
  controller_interface::return_type update(const rclcpp::Time &time, const rclcpp::Duration &) override {
    if (t0_ns_ < 0) t0_ns_ = time.ns;
    double t = static_cast<double>(time.ns - t0_ns_) * 1e-9;
    double q[2] = {state_interfaces_[0].get_value(), state_interfaces_[1].get_value()};
    double qdot[2] = {state_interfaces_[2].get_value(), state_interfaces_[3].get_value()};
    double y[2], t_exp = NAN;
    bool fresh = image.read_new(y, &t_exp);
    // exposure time on the controller's clock; NaN (unknown) if the camera gave none
    double te = fresh && std::isfinite(t_exp) ? t_exp - static_cast<double>(t0_ns_) * 1e-9 : NAN;
    if (fresh && !(te >= 0.0 && te <= t)) te = NAN;
    double tau[2];
    last_status = avservo_step(ctrl_, t, q, qdot, fresh ? y : nullptr, te, tau);
    if (last_status < 0) return controller_interface::return_type::ERROR;  // message: avservo_message(ctrl_)
    command_interfaces_[0].set_value(tau[0]);
    command_interfaces_[1].set_value(tau[1]);
    return controller_interface::return_type::OK;
  }

  const ::AvservoController *handle() const { return ctrl_; }

  ImagePointSlot image;  // fed by the image-point subscription's callback
  int last_status = AVSERVO_OK;

 private:
  ::AvservoController *ctrl_ = nullptr;
  int64_t t0_ns_ = -1;
};

}  // namespace avservo_ros
