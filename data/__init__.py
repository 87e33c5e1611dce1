"""The facts shimmylib reads (Appendix B, the paper's claims, the errata), shipped in the wheel as ``shimmylib.data``."""
