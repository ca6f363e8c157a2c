MODULE Cell3_Seams
    !***********************************************************
    ! Module:  Cell3_Seams
    ! Cell 3, fixture B. Taught 2024-03-12, touched up 2024-05-02.
    ! Do not edit the targets by hand: re-teach with the pendant.
    !***********************************************************
    PERS tooldata tSMR:=[TRUE,[[0,0,118],[1,0,0,0]],[0.3,[0,0,40],[1,0,0,0],0,0,0]];
    TASK PERS wobjdata wFixture:=[FALSE,TRUE,"",[[0,0,0],[1,0,0,0]],[[0,0,0],[1,0,0,0]]];
    CONST jointtarget jHome:=[[0,0,0,0,30,0],[9E+09,9E+09,9E+09,9E+09,9E+09,9E+09]];
    ! seam A start and end
    CONST robtarget pSeamA10:=[[400,0,400],[0,0,1,0],[0,0,0,0],[9E+09,9E+09,9E+09,9E+09,9E+09,9E+09]];
    CONST robtarget pSeamA20:=[[350,-150,350],
                               [0,0.258819,0.965926,0],
                               [-1,0,0,0],
                               [9E+09,9E+09,9E+09,9E+09,9E+09,9E+09]];
    LOCAL PERS robtarget pSeamB10:=[[300,200,450],[0,0,1,0],[0,0,0,0],[9E9,9E9,9E9,9E9,9E9,9E9]];
    VAR robtarget pTemp;
    CONST robtarget pPath{2}:=[[[420,-60,300],[0,-0.173648,0.984808,0],[-1,0,-1,0],[9E+09,9E+09,9E+09,9E+09,9E+09,9E+09]],
        [[330,40,500],[0,0,0.9659258,0.258819],[-1,0,-1,0],[9E+09,9E+09,9E+09,9E+09,9E+09,9E+09]]];
    CONST num nPasses:=2;

    PROC main()
        MoveAbsJ jHome\NoEOffs, v1000, z50, tSMR;
        FOR i FROM 1 TO nPasses DO
            seam_a;
            seam_b;
        ENDFOR
        MoveAbsJ jHome\NoEOffs, v1000, fine, tSMR;
    ENDPROC

    PROC seam_a()
        MoveJ pSeamA10, v500, z10, tSMR\WObj:=wFixture;
        MoveL pSeamA20, v100, fine, tSMR\WObj:=wFixture;  ! end of seam A [not a target]
        TPWrite "seam A done! [check]";
    ENDPROC

    PROC seam_b()
        ! inline targets, as recorded
        MoveL [[380,120,350],[0,0.7071068,0.7071068,0],[0,0,1,0],[9E+09,9E+09,9E+09,9E+09,9E+09,9E+09]],
            v200, fine, tSMR\WObj:=wFixture;
        MoveL Offs(pSeamB10,0,0,50), v200, z5, tSMR\WObj:=wFixture;
        MoveL pSeamB10, v50, fine, tSMR\WObj:=wFixture;
        MoveL pPath{1}, v50, z1, tSMR\WObj:=wFixture;
        MoveL pPath{2}, v50, fine, tSMR\WObj:=wFixture;
    ENDPROC

    PROC go_over(PERS robtarget tgt)
        MoveJ RelTool(tgt,0,0,-100), v500, z20, tSMR;
    ENDPROC
ENDMODULE
