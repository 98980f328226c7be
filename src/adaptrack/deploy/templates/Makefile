# Builds build/libadaptrack_controller.so against the installed Pinocchio's compiled
# instantiations (libpinocchio_default): no rebuild of its templates (about 10 s, < 1 GB).
#
#   make                                  # Pinocchio from pip (the `pin` wheel), found through python3
#   make PINOCCHIO_PREFIX=/opt/openrobots # or any prefix with include/pinocchio and lib/libpinocchio_default
PYTHON ?= python3
PINOCCHIO_PREFIX ?= $(shell $(PYTHON) -c "import pathlib, pinocchio; print(pathlib.Path(pinocchio.__file__).resolve().parents[4])")
CXX ?= c++
# -ffp-contract=off, no fast-math: the arithmetic of adaptrack's engines (docs/deploy.md).
CXXFLAGS ?= -O2
CXXFLAGS += -ffp-contract=off -std=c++17 -fPIC -w
DEFINES = -DNDEBUG -DPINOCCHIO_ENABLE_TEMPLATE_INSTANTIATION -DBOOST_MPL_LIMIT_LIST_SIZE=30 \
  -DBOOST_MPL_LIMIT_VECTOR_SIZE=30 -DBOOST_MPL_CFG_NO_PREPROCESSED_HEADERS -DBOOST_FUSION_INVOKE_MAX_ARITY=12
INCLUDES = -Iinclude -I$(PINOCCHIO_PREFIX)/include -I$(PINOCCHIO_PREFIX)/include/eigen3
# --no-undefined: a Pinocchio lacking an instantiation adaptrack/pinocchio_calls.hpp declares fails here, by name.
NO_UNDEFINED_Linux = -Wl,--no-undefined
LIBS = -L$(PINOCCHIO_PREFIX)/lib -lpinocchio_default -Wl,-rpath,$(PINOCCHIO_PREFIX)/lib $(NO_UNDEFINED_$(shell uname -s))

build/libadaptrack_controller.so: src/adaptrack_controller.cpp include/adaptrack_controller.h include/adaptrack/controller.hpp include/adaptrack/pinocchio_calls.hpp
	mkdir -p build
	$(CXX) $(CXXFLAGS) $(EXTRA_FLAGS) $(DEFINES) $(INCLUDES) -shared src/adaptrack_controller.cpp -o $@ $(LIBS)

clean:
	rm -rf build

.PHONY: clean
