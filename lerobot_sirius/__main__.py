from lerobot_sirius.cli import main

# Guarded: LeRobot's plugin loader (--policy.discover_packages_path=lerobot_sirius) imports every
# submodule of the package, this one included.
if __name__ == "__main__":
    raise SystemExit(main())
