// A minimal stand-in for the parts of ros2_control that a controller touches (no ROS on this
// machine): the interface handles, the lifecycle return codes, time. Names and signatures follow
// controller_interface / hardware_interface (Humble and later) so that the controller class in
// avservo_controller.hpp compiles against the real headers with the includes swapped
// (docs/deploy.md, "ros2_control").
#pragma once

#include <cstdint>
#include <string>
#include <vector>

namespace rclcpp {
struct Time {
  int64_t ns = 0;
  double seconds() const { return static_cast<double>(ns) * 1e-9; }
};
struct Duration {
  int64_t ns = 0;
  double seconds() const { return static_cast<double>(ns) * 1e-9; }
};
}  // namespace rclcpp

namespace rclcpp_lifecycle {
struct State {};
}

namespace hardware_interface {
// a joint's state or command value, owned by the hardware
struct Handle {
  std::string prefix, name;
  double *value;
  double get_value() const { return *value; }
  bool set_value(double v) {
    *value = v;
    return true;
  }
  std::string get_name() const { return prefix + "/" + name; }
};
using LoanedStateInterface = Handle;
using LoanedCommandInterface = Handle;
}  // namespace hardware_interface

namespace controller_interface {
enum class return_type { OK, ERROR };
enum class interface_configuration_type { ALL, INDIVIDUAL, NONE };
struct InterfaceConfiguration {
  interface_configuration_type type;
  std::vector<std::string> names;
};
using CallbackReturn = return_type;  // rclcpp_lifecycle's SUCCESS / ERROR / FAILURE, reduced

// what controller_interface::ControllerInterface gives a controller: the loaned interfaces,
// filled by the controller manager in the order the configurations asked for
class ControllerInterface {
 public:
  virtual ~ControllerInterface() = default;
  virtual InterfaceConfiguration command_interface_configuration() const = 0;
  virtual InterfaceConfiguration state_interface_configuration() const = 0;
  virtual CallbackReturn on_init() = 0;
  virtual CallbackReturn on_configure(const rclcpp_lifecycle::State &) = 0;
  virtual CallbackReturn on_activate(const rclcpp_lifecycle::State &) = 0;
  virtual CallbackReturn on_deactivate(const rclcpp_lifecycle::State &) = 0;
  virtual return_type update(const rclcpp::Time &time, const rclcpp::Duration &period) = 0;

  std::vector<hardware_interface::LoanedStateInterface> state_interfaces_;
  std::vector<hardware_interface::LoanedCommandInterface> command_interfaces_;
  // stands in for get_node()->get_parameter("config_file")
  std::string param_config_file;
};
}  // namespace controller_interface
