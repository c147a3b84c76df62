add_subdirectory(parallax)
