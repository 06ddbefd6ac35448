// The ros2_control-shaped controller (avservo_controller.hpp) driven as a controller manager
// drives it, at 1 kHz, on the Sec. 6 arm of examples/c/sec6_arm.h as the "hardware" (RK4 at
// 0.1 ms), with a camera thread stand-in publishing the image point at 125 Hz, 4 ms late.
//   avservo_ros_demo CONFIG [DURATION_S]
#include <cstdio>
#include <cstdlib>
#include <deque>

#include "../c/sec6_arm.h"
#include "avservo_controller.hpp"

int main(int argc, char **argv) {
  if (argc < 2) {
    std::fprintf(stderr, "usage: %s CONFIG [DURATION_S]\n", argv[0]);
    return 2;
  }
  const double duration = argc > 2 ? std::atof(argv[2]) : 5.0;
  Sec6 arm;
  double q0[2] = SEC6_Q0;
  sec6_init(&arm, q0);
  double x[4] = {q0[0], q0[1], 0.0, 0.0}, effort[2] = {0.0, 0.0};

  avservo_ros::VisualServoController c;
  c.param_config_file = argv[1];
  c.state_interfaces_ = {{"joint1", "position", &x[0]}, {"joint2", "position", &x[1]},
                         {"joint1", "velocity", &x[2]}, {"joint2", "velocity", &x[3]}};
  c.command_interfaces_ = {{"joint1", "effort", &effort[0]}, {"joint2", "effort", &effort[1]}};
  rclcpp_lifecycle::State st;
  if (c.on_init() != controller_interface::CallbackReturn::OK ||
      c.on_configure(st) != controller_interface::CallbackReturn::OK ||
      c.on_activate(st) != controller_interface::CallbackReturn::OK) {
    return 1;
  }
  const int64_t t_start = 1'700'000'000'000'000'000LL;  // a wall-clock-like epoch: the controller's clock starts at activation
  struct Pending {
    int64_t t_delivery, t_exposure;
    double y[2];
  };
  std::deque<Pending> in_flight;
  const int64_t rk4 = 100'000, tick = 1'000'000, frame = 8'000'000, latency = 4'000'000;
  int worst = AVSERVO_OK;
  for (int64_t t = 0; t <= static_cast<int64_t>(duration * 1e9 + 0.5); t += rk4) {
    if (t % frame == 0) {  // exposure
      Pending p{t + latency, t, {0.0, 0.0}};
      sec6_image(&arm, x, p.y);
      in_flight.push_back(p);
    }
    while (!in_flight.empty() && in_flight.front().t_delivery <= t) {  // the detector publishes
      const Pending &p = in_flight.front();
      c.image.write(p.y[0], p.y[1], (t_start + p.t_exposure) * 1e-9);
      in_flight.pop_front();
    }
    if (t % tick == 0) {  // the controller manager's cycle: read, update, write
      if (c.update(rclcpp::Time{t_start + t}, rclcpp::Duration{tick}) != controller_interface::return_type::OK) {
        std::fprintf(stderr, "update failed: %s\n", avservo_message(c.handle()));
        return 1;
      }
      if (c.last_status > worst) worst = c.last_status;
    }
    sec6_rk4(&arm, x, effort, rk4 * 1e-9);
  }
  c.on_deactivate(st);
  double y_c[2];
  sec6_image(&arm, x, y_c);
  std::printf("avservo_ros_demo: %.3f s, q = [%.6f %.6f] rad, y_c = [%.3f %.3f] px, events %llu, worst status %d, safe_stopped %d\n",
              duration, x[0], x[1], y_c[0], y_c[1], static_cast<unsigned long long>(avservo_event_count(c.handle())), worst,
              avservo_safe_stopped(c.handle()));
  return 0;
}
