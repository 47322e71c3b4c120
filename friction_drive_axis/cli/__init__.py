"""Command-line tools: argparse, main(argv) -> int."""
