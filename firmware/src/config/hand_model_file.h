// Reading the hand model file (TOML, format "allegro-hand-model/1", firmware/README.md "Hand
// model file") into a HandModel: configuration (allegro_config), not the pure core.
#pragma once

#include <string>
#include <string_view>

#include "hand_model.h"

namespace allegro {

/// Parses a model file. Throws std::runtime_error naming the file, the key and what is wrong
/// (unknown format, missing key, wrong array length, non-unit axis, bad quaternion, ...).
HandModel ReadHandModel(const std::string& path);
/// Same, from TOML text (`origin` names the source in error messages).
HandModel ParseHandModel(std::string_view toml_text, const std::string& origin);

}  // namespace allegro
