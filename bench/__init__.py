"""kinik's IK benchmark against its peers (TRAC-IK's protocol). Run: python -m bench --help.

See bench/README.md. The peers are optional: pip install -e ".[bench]".
"""
