// Minimal flag parser shared by the CLI's sub-commands: `--name value`,
// `--name=value`, `--flag`, and positional arguments. Unknown flags are an
// error naming the flag.
#pragma once

#include <cstdint>
#include <map>
#include <optional>
#include <set>
#include <string>
#include <vector>

#include "engine/status.hpp"

namespace grasprt::cli {

class Args {
 public:
  // `valued` flags take a value; `switches` do not. Names without dashes.
  static Result<Args> parse(int argc, char** argv, const std::set<std::string>& valued,
                            const std::set<std::string>& switches);

  const std::vector<std::string>& positional() const { return positional_; }
  bool has(const std::string& name) const { return values_.count(name) > 0; }
  std::optional<std::string> get(const std::string& name) const;
  std::string get_or(const std::string& name, const std::string& fallback) const;
  // Parses the flag as a number; errors name the flag and the bad text.
  Result<int64_t> get_int(const std::string& name, int64_t fallback) const;
  Result<double> get_double(const std::string& name, double fallback) const;

 private:
  std::map<std::string, std::string> values_;
  std::vector<std::string> positional_;
};

// Prints "grasprt <cmd>: <status>" to stderr and returns the exit code for it.
int report_error(const char* command, const Status& status);

}  // namespace grasprt::cli
