"""The shipped demonstration recordings (installed as ``sb3_boos.demos.data``); see README.md here."""
