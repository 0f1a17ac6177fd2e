"""The radt-lab command line and visual lab."""
