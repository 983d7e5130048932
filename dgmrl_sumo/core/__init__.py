"""The bottom layer: errors, paths, files, yaml, configs, devices and seeding. Imports nothing of the package above it."""
