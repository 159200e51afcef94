from sb3_boos.cli import main

main()
