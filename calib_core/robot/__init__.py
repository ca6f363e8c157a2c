"""The robot side: measurement programs out, programs filtered in, ISO 9283."""
